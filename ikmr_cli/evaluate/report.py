"""Write an ``Evaluation`` as OUT/evaluation.md (tables, figures, the command), OUT/evaluation.json (every
number) and the PNG figures (robustness curves, one latent correlation matrix per checkpoint).
Every file is written atomically; nothing in the report is typed in, it is all formatted from the run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ikmr_cli.evaluate.quality import RANGE_BAND
from ikmr_cli.evaluate.suite import Evaluation
from ikmr_cli.files import save_figure, write_text
from ikmr_cli.model import features as ft
from ikmr_cli.model.latent import plot_correlation
from ikmr_cli.pipeline.guard import GuardConfig
from ikmr_cli.robot.g1 import NUM_DOF

ROBUSTNESS_PNG = "robustness.png"
GUARD = GuardConfig()


def _num(x: float | None, fmt: str = ".3g") -> str:
    return "—" if x is None else format(x, fmt)


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def plot_robustness(ev: Evaluation, path: Path) -> None:
    """AKTE (cm) and MKJA (m/s^2) against the root-noise std, one line per method."""
    fig = Figure(figsize=(10, 4))
    ax = fig.subplots(1, 2)
    for m in ev.methods:
        pts = [p for p in ev.robustness if p.method == m["name"]]
        noise_cm = [100 * p.noise for p in pts]
        ax[0].plot(noise_cm, [100 * p.akte_m for p in pts], "o-", label=m["name"])
        ax[1].plot(noise_cm, [p.mkja for p in pts], "o-", label=m["name"])
    ax[0].set(xlabel="root translation noise std (cm)", ylabel="AKTE (cm)", title="(a) key-joint drift from clean")
    ax[1].set(xlabel="root translation noise std (cm)", ylabel="MKJA (m/s²)", title="(b) key-joint acceleration")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    save_figure(path, fig)


def latent_png(name: str) -> str:
    return f"latent_{name}.png"


def finetune_rows(ev: Evaluation) -> list[str]:
    """For each finetuned checkpoint evaluated beside its parent: its finetuning criteria, measured."""
    q = {r.method: r for r in ev.quality}
    # a finetuned checkpoint beside its parent run the same way (both refined, or both not)
    by_sha = {(m["sha256"], m.get("refine", True)): m["name"] for m in ev.methods if m["sha256"]}
    out = []
    for m in ev.methods:
        parent = by_sha.get((m["parent_sha256"], m.get("refine", True)))
        if parent is None:
            continue
        a, b = q[parent], q[m["name"]]
        rows = [["mean jerk (rad/s³)", a.mean_jerk_rad_s3, b.mean_jerk_rad_s3],
                ["mean acc (rad/s²)", a.mean_acc_rad_s2, b.mean_acc_rad_s2],
                ["mean residual (BW)", a.residual_bw_mean, b.residual_bw_mean],
                ["infeasible frames", a.infeasible_frame_fraction, b.infeasible_frame_fraction],
                ["mean assist (BW)", a.assist_mean_force_bw, b.assist_mean_force_bw],
                ["key-body error vs teacher (cm)", a.key_body_mean_cm, b.key_body_mean_cm]]
        verdict = {
            "residual lower": b.residual_bw_mean < a.residual_bw_mean,
            "jerk not higher": b.mean_jerk_rad_s3 <= a.mean_jerk_rad_s3,
            "assist lower": None if None in (a.assist_mean_force_bw, b.assist_mean_force_bw)
            else b.assist_mean_force_bw < a.assist_mean_force_bw,
            "key-body error not worse by more than 1 cm": b.key_body_mean_cm <= a.key_body_mean_cm + 1.0,
        }
        out += [f"`{m['name']}` against its parent `{parent}`:", "",
                _table(["figure", parent, m["name"], "change"],
                       [[r[0], _num(r[1], ".3f"), _num(r[2], ".3f"),
                         "—" if None in (r[1], r[2]) else format(r[2] - r[1], "+.3f")] for r in rows]),
                "", "; ".join(f"{k}: {'—' if v is None else 'yes' if v else 'no'}" for k, v in verdict.items()) + ".",
                ""]
    return out


def source_kind(clip_id: str) -> str:
    """A clip's source kind: the first folder of its path under the data root (``clip_id`` joins the
    folders with ``__``), or "(top level)"."""
    return clip_id.split("__", 1)[0] if "__" in clip_id else "(top level)"


def source_rows(ev: Evaluation) -> list[str]:
    """By source kind and per clip, for every checkpoint: key-body distance to the teacher, pelvis height
    against the teacher's, and the clips the guard rejects (the converter redoes those by IK)."""
    checkpoints = [r for r in ev.quality if r.fallback_clips is not None]
    if not checkpoints:
        return []
    kinds = sorted({source_kind(c["id"]) for c in ev.clips})
    rows = []
    for r in checkpoints:
        for kind in kinds:
            clips = [v | {"id": k} for k, v in r.per_clip.items() if source_kind(k) == kind]
            mean = np.average([c["key_body_mean_cm"] for c in clips], weights=[c["frames"] for c in clips])
            rows.append([r.method, kind, str(len(clips)), _num(mean, ".1f"),
                         _num(max(c["key_body_p95_cm"] for c in clips), ".1f"),
                         _num(max(c["key_body_mean_cm"] for c in clips), ".1f"),
                         _num(max(abs(c["pelvis_height_cm"]) for c in clips), ".1f"),
                         str(sum(1 for c in clips if c["id"] in r.fallback_clips))])
    per_clip = [[r.method, k, _num(v["key_body_mean_cm"], ".1f"), _num(v["key_body_p95_cm"], ".1f"),
                 _num(v["pelvis_height_cm"], "+.1f"), _num(100 * v["guard"]["outlier_share"], ".2f"),
                 _num(100 * v["guard"]["key_body_m"], ".1f"), _num(v["guard"]["height_range_ratio"], ".2f"),
                 "IK" if k in r.fallback_clips else ""]
                for r in checkpoints for k, v in r.per_clip.items()]
    return [
        "## By source kind",
        "",
        "Per source kind (the clip's first folder): key-body distance to the IK teacher (frame-weighted mean "
        "over the clips, the largest clip p95, the largest clip mean), the largest mean pelvis height "
        "difference to the teacher's, and how many clips the guard rejects (`ikmr convert` redoes them by IK "
        "with the default `--fallback ik`).",
        "",
        _table(["method", "source", "clips", "key-body mean (cm)", "worst clip p95 (cm)", "worst clip mean (cm)",
                "worst pelvis height (cm)", "guard rejects"], rows),
        "",
        "## Per clip",
        "",
        "Key-body distance to the teacher, mean pelvis height minus the teacher's, and the guard's measures: "
        "inputs beyond 6 sigma of the training data, key bodies from the scaled human keypoints, the pelvis "
        f"height range over the scaled source's (judged where the source's is at least "
        f"{100 * GUARD.min_source_range_m:g} cm; fails below {GUARD.min_height_range_ratio:g}x).",
        "",
        _table(["method", "clip", "key-body mean (cm)", "p95 (cm)", "pelvis height (cm)", "guard: inputs > 6σ (%)",
                "guard: from keypoints (cm)", "guard: height range ratio", "fallback"], per_clip),
        "",
    ]


def _span(values: list[float | None], fmt: str = ".2f") -> str:
    """"lo-hi" of the values that are not None ("—" when none)."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "—"
    lo, hi = min(vals), max(vals)
    return _num(lo, fmt) if lo == hi else f"{_num(lo, fmt)}-{_num(hi, fmt)}"


def _residual(clips: list[dict]) -> float | None:
    """The ballistic residual of several clips, weighted by the flight frames each is over."""
    pairs = [(c["ballistic_residual_g"], c["ballistic_frames"]) for c in clips if c["ballistic_frames"]]
    return float(np.average([r for r, _ in pairs], weights=[n for _, n in pairs])) if pairs else None


def _share(x: float | None) -> str:
    return _num(None if x is None else 100 * x, ".0f") + " %"


def vertical_rows(ev: Evaluation) -> list[str]:
    """The vertical-motion section: per method, per source kind and per clip, method beside the teacher."""
    teacher = ev.quality[0]
    band = f"{RANGE_BAND[0]:g}-{RANGE_BAND[1]:g}x"
    kinds = sorted({source_kind(c["id"]) for c in ev.clips})
    pooled = [[r.method, _share(r.vertical["range_ratio_within"]), _share(r.vertical["floor_range_ratio_within"]),
               _span([r.vertical["range_ratio_min"], r.vertical["range_ratio_max"]]),
               str(r.vertical["flight_frames"]), _num(r.vertical["pelvis_height_err_p95_cm"], ".1f"),
               _num(r.vertical["ballistic_residual_g"], ".2f"), str(r.vertical["ballistic_frames"])]
              for r in ev.quality]
    by_kind, per_clip = [], []
    for r in ev.quality[1:]:
        for kind in kinds:
            ids = [c["id"] for c in ev.clips if source_kind(c["id"]) == kind]
            ours, theirs = [r.per_clip[i] for i in ids], [teacher.per_clip[i] for i in ids]
            by_kind.append([r.method, kind, str(len(ids)), _span([c["source_pelvis_range_m"] for c in ours]),
                            _span([c["pelvis_range_ratio"] for c in ours]),
                            _span([c["pelvis_range_ratio"] for c in theirs]),
                            f"{sum(c['flight_frames'] for c in ours)} / {sum(c['flight_frames'] for c in theirs)}",
                            _num(max(c["pelvis_height_err_p95_cm"] for c in ours), ".1f"),
                            f"{_num(_residual(ours), '.2f')} / {_num(_residual(theirs), '.2f')}"])
        for i in (c["id"] for c in ev.clips):
            a, b = r.per_clip[i], teacher.per_clip[i]
            per_clip.append([r.method, i, _num(a["source_pelvis_range_m"], ".3f"), _num(a["pelvis_range_ratio"], ".2f"),
                             _num(b["pelvis_range_ratio"], ".2f"), f"{a['flight_frames']} / {b['flight_frames']}",
                             _num(a["pelvis_height_err_p95_cm"], ".1f"),
                             f"{_num(a['ballistic_residual_g'], '.2f')} / {_num(b['ballistic_residual_g'], '.2f')}"])
    return [
        "## Vertical motion",
        "",
        "Does a run still rise and a jump still leave the floor (evaluate/vertical.py)? Pelvis height range "
        "(1st to 99th percentile) over the scaled source's (the pelvis height its standing legs give, times "
        "the leg ratio: in stance the pelvis with its lowest foot part on the floor, in a flight its own arc), "
        f"and the share of clips within {band}, also of the range above the source's floor line (the "
        "teacher's pelvis target, which counts a whole body rising and falling with its feet); flight "
        "frames: no foot geom within 2 cm of the floor (MuJoCo kinematics); the per-frame pelvis height error against the teacher (95th "
        "percentile over every frame); the ballistic residual: |a_z + g| / g of the whole-body centre of mass "
        "over the flight frames between flight frames (0: a free fall; 1: a body held up in the air).",
        "",
        _table(["method", f"clips within {band}", "the same above the floor line", "range ratio", "flight frames",
                "pelvis height error p95 (cm)", "ballistic residual (g)", "over frames"], pooled),
        "",
        "By source kind (method / teacher where two figures share a cell; the height error is the largest "
        "clip's):",
        "",
        _table(["method", "source", "clips", "scaled source range (m)", "range ratio", "teacher's range ratio",
                "flight frames", "height error p95 (cm)", "ballistic residual (g)"], by_kind),
        "",
        "Per clip (method / teacher):",
        "",
        _table(["method", "clip", "scaled source range (m)", "range ratio", "teacher's", "flight frames",
                "height error p95 (cm)", "ballistic residual (g)"], per_clip),
        "",
    ]


def plausibility_rows(ev: Evaluation) -> list[str]:
    """The frame counts behind the checks, pooled over every clip's frames, beside the key-body distance."""
    rows = [[r.method, _num(100 * r.plausibility["self_collision_frames"], ".1f") + " %",
             _num(100 * r.plausibility["no_floor_contact_frames"], ".1f") + " %",
             _num(100 * r.plausibility["penetration_frames"], ".1f") + " %",
             _num(r.plausibility["stance_sliding_cm_s"], ".1f"), _num(100 * r.plausibility["stance_share"], ".0f") + " %",
             _num(r.residual_bw_mean, ".4f"), _num(100 * r.infeasible_frame_fraction, ".1f") + " %",
             _num(r.key_body_mean_cm, ".2f")] for r in ev.quality]
    return [
        "Plausibility, pooled over every frame of every clip: frames with two robot geoms interpenetrating "
        "deeper than 1 cm, with no robot geom within the 3 cm contact band of the floor, with a geom more "
        "than 1 cm in the floor; the standing feet's sliding over every standing step, and the share of "
        "(frame, foot) pairs that stand (docs/validate.md); the dynamic-feasibility residual and infeasible "
        "frames; key-body distance to the teacher.",
        "",
        _table(["method", "self-collision > 1 cm", "no geom within 3 cm of the floor", "in the floor > 1 cm",
                "stance sliding (cm/s)", "feet standing", "mean residual (BW)", "infeasible frames",
                "key-body to teacher (cm)"], rows),
        "",
    ]


def markdown(ev: Evaluation) -> str:
    names = [m["name"] for m in ev.methods]
    q = {r.method: r for r in ev.quality}
    ik = q[names[0]]
    frames = sum(c["frames"] for c in ev.clips)
    out = [
        "# Evaluation: the IK baseline and IKMR checkpoints on held-out clips",
        "",
        "Every number below was produced by this command (and is in `evaluation.json`):",
        "",
        f"```\n{ev.command}\n```",
        "",
        f"ikmr {ev.environment['ikmr_version']}, torch {ev.environment['torch']} "
        f"({ev.environment['torch_threads']} threads, {ev.environment['cpus']} CPUs, "
        f"{ev.environment['machine']}); noise seed {ev.seed}.",
        "",
        "## Data",
        "",
        f"{len(ev.clips)} clips from `{ev.data}`, {frames} frames at the model rate ({ft.MODEL_FPS:g} fps, "
        f"{frames / ft.MODEL_FPS:.1f} s): " + ", ".join(f"{c['id']} ({c['frames']})" for c in ev.clips) + ".",
        "",
        "## Methods",
        "",
        _table(["method", "stage", "sha256", "finetuned from", "steps", "curation"], [
            [m["name"], m.get("stage", "baseline (teacher)"), (m["sha256"] or "—")[:12],
             (m["parent_sha256"] or "—")[:12], str(m.get("steps", "—")), m.get("curation") or "—"]
            for m in ev.methods]),
        "",
        "## Throughput",
        "",
        "Clean clips already read and resampled, retargeted end to end (features, windows, model, overlap "
        "blend, decode, limits, ground for IKMR; mink IK per frame for the baseline), one process, in the "
        "same run; the model and the solver are built before the clock starts.",
        "",
        _table(["method", "frames", "seconds", "frames/s", "x IK"], [
            [r.method, str(r.frames), _num(r.seconds, ".3f"), _num(r.frames_per_s, ",.0f"),
             _num(r.frames_per_s / ik.frames_per_s, ".1f")] for r in ev.quality]),
        "",
        "## Smoothness (paper Table 2)",
        "",
        f"Mean absolute joint acceleration and jerk over the {NUM_DOF} joints and all frames (finite differences).",
        "",
        _table(["method", "mean acc (rad/s²)", "mean jerk (rad/s³)"],
               [[r.method, _num(r.mean_acc_rad_s2, ".2f"), _num(r.mean_jerk_rad_s3, ".1f")] for r in ev.quality]),
        "",
        "## Robustness to root noise",
        "",
        "Zero-mean Gaussian noise of the given std added to every coordinate of the source root translation, "
        "the same samples for every method. AKTE: mean distance of the key joints (pelvis, knees, ankles, "
        "wrists) from the same method's output on the clean clip; MKJA: mean norm of their linear acceleration.",
        "",
        f"![robustness]({ROBUSTNESS_PNG})",
        "",
    ]
    header = ["noise std (cm)", *(f"{n} AKTE (cm)" for n in names), *(f"{n} MKJA (m/s²)" for n in names)]
    rows = []
    for s in ev.noises:
        pts = {p.method: p for p in ev.robustness if p.noise == s}
        rows.append([_num(100 * s, "g"), *(_num(100 * pts[n].akte_m, ".2f") for n in names),
                     *(_num(pts[n].mkja, ".2f") for n in names)])
    out += [_table(header, rows), ""]
    out += [
        "## Seams",
        "",
        "Seam jerk ratio: joint jerk within `overlap` frames of a window seam over jerk elsewhere (1.0: seamless), "
        "mean over the clips long enough to have a seam. The IK baseline has no windows: its ratio at the same "
        "frames shows what the motion itself does there.",
        "",
        _table(["method", "seam jerk ratio", "clips"],
               [[r.method, _num(r.seam_jerk_ratio, ".3f"), str(r.seam_clips)] for r in ev.quality]),
        "",
        "## Key-body error against the IK teacher",
        "",
        "Distance of the 14 G1 key bodies (pelvis, hips, knees, ankles, torso, shoulders, elbows, wrists) from "
        "the IK baseline's on the same clean clip, over all frames and bodies.",
        "",
        _table(["method", "mean (cm)", "p95 (cm)"],
               [[r.method, _num(r.key_body_mean_cm, ".2f"), _num(r.key_body_p95_cm, ".2f")]
                for r in ev.quality if r.key_body_mean_cm is not None]),
        "",
        *source_rows(ev),
        *vertical_rows(ev),
        "## Joint limits",
        "",
        _table(["method", "frames outside a limit", "worst excess (rad)"],
               [[r.method, _num(100 * r.limit_frame_fraction, ".1f") + " %", _num(r.limit_worst_rad, ".2g")]
                for r in ev.quality]),
        "",
        "## Feasibility checks (physics.checks, default thresholds)",
        "",
        "Fraction of clips that pass each check, and every check.",
        "",
    ]
    checks = list(ev.quality[0].check_pass)
    rows = [[c, *(_num(100 * q[n].check_pass[c], ".0f") + " %" for n in names)] for c in checks]
    rows.append(["**all checks**", *(_num(100 * q[n].checks_passed, ".0f") + " %" for n in names)])
    out += [_table(["check", *names], rows), "", *plausibility_rows(ev)]
    out += [
        "## Dynamic feasibility (physics.dynamics)",
        "",
        "The base wrench each frame needs (inverse dynamics) against what the floor can give through the "
        "touching sole corners (friction pyramids, centre of pressure inside the sole): the residual no floor "
        "could supply (mean, in body weights), the frames where it exceeds the `dynamic_feasibility` "
        "threshold, and the frames with every torque within its limit once the floor's forces are applied.",
        "",
        _table(["method", "mean residual (BW)", "infeasible frames", "torques within limits"],
               [[r.method, _num(r.residual_bw_mean, ".4f"), _num(100 * r.infeasible_frame_fraction, ".1f") + " %",
                 _num(100 * r.torque_ok_frame_fraction, ".1f") + " %"] for r in ev.quality]),
        "",
        "## Assistance needed in the tracker",
        "",
        "Each clean output played in the MuJoCo tracker (PD at the G1 gains and torque limits, contacts on, a "
        "bounded pelvis assist): assist force as a fraction of body weight (mean over frames, largest frame), "
        "assist torque, tracking errors (over the clips whose simulation did not diverge), and the share of clips "
        "within the finetuning curation thresholds.",
        "",
        _table(["method", "mean assist (BW)", "peak assist (BW)", "mean torque (N m)", "joint err (rad)",
                "key-body err (m)", "diverged", "within curation"],
               [[r.method, _num(r.assist_mean_force_bw, ".3f"), _num(r.assist_peak_force_bw, ".2f"),
                 _num(r.assist_mean_torque_nm, ".1f"), _num(r.track_joint_err_rad, ".3f"),
                 _num(r.track_body_err_m, ".3f"), str(r.track_diverged), _num(100 * r.curated_fraction, ".0f") + " %"]
                for r in ev.quality]),
        "",
        "## Latent correlation",
        "",
    ]
    if ev.latent:
        out += [
            "Pearson correlation between the time-mean human latent E_A of each held-out clip and the robot "
            "latent E_B of its IK output (paired on the diagonal). Finetuning trains D_B only, so a finetuned "
            "checkpoint has its parent's encoders and figures.",
            "",
            _table(["checkpoint", "max", "mean diagonal", "mean off-diagonal"],
                   [[n, _num(r.max, ".4f"), _num(r.mean_diagonal, ".4f"), _num(r.mean_off_diagonal, ".4f")]
                    for n, r in ev.latent.items()]),
            "",
            *(f"![latent {n}]({latent_png(n)})" for n in ev.latent),
            "",
        ]
    else:
        out += ["Not measured: it needs at least 2 clips and one checkpoint.", ""]
    fine = finetune_rows(ev)
    if fine:
        out += ["## Finetuned against pretrained", "", *fine]
    return "\n".join(out)


def write_report(ev: Evaluation, out_dir: Path | str) -> Path:
    """evaluation.md, evaluation.json and the figures in ``out_dir``; returns the markdown path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plot_robustness(ev, out_dir / ROBUSTNESS_PNG)
    for name, report in ev.latent.items():
        plot_correlation(report, out_dir / latent_png(name))
    write_text(out_dir / "evaluation.json", json.dumps(ev.to_dict(), indent=1))
    md = out_dir / "evaluation.md"
    write_text(md, markdown(ev) + "\n")
    return md
