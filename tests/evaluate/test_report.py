"""The evaluation report's finetuned-against-parent rows (evaluate/report.py)."""

from __future__ import annotations

from types import SimpleNamespace

from ikmr_cli.evaluate.report import finetune_rows


def _q(name: str, residual: float, jerk: float) -> SimpleNamespace:
    return SimpleNamespace(method=name, mean_jerk_rad_s3=jerk, mean_acc_rad_s2=1.0, residual_bw_mean=residual,
                           infeasible_frame_fraction=0.1, assist_mean_force_bw=0.2, key_body_mean_cm=3.0)


def test_a_finetuned_method_is_judged_against_its_parent_run_the_same_way():
    methods = [
        {"name": "v2", "sha256": "p", "parent_sha256": None, "refine": True},
        {"name": "v3", "sha256": "c", "parent_sha256": "p", "refine": True},
        {"name": "v2 unrefined", "sha256": "p", "parent_sha256": None, "refine": False},
        {"name": "v3 unrefined", "sha256": "c", "parent_sha256": "p", "refine": False},
    ]
    quality = [_q("v2", 0.03, 300.0), _q("v3", 0.02, 310.0), _q("v2 unrefined", 0.04, 140.0),
               _q("v3 unrefined", 0.05, 120.0)]
    text = "\n".join(finetune_rows(SimpleNamespace(methods=methods, quality=quality)))
    assert "`v3` against its parent `v2`:" in text
    assert "`v3 unrefined` against its parent `v2 unrefined`:" in text
    refined, unrefined = text.split("`v3 unrefined`")
    assert "residual lower: yes; jerk not higher: no" in refined
    assert "residual lower: no; jerk not higher: yes" in unrefined


def _clip(ratio: float, flight: int, residual: float | None, err: float | None = None) -> dict:
    out = {"source_pelvis_range_m": 0.2, "pelvis_range_ratio": ratio, "floor_range_ratio": 1.5 * ratio,
           "flight_frames": flight,
           "ballistic_residual_g": residual, "ballistic_frames": flight - 2 if residual is not None else 0}
    return out if err is None else out | {"pelvis_height_err_p95_cm": err}


def test_vertical_rows_put_the_method_beside_the_teacher_per_kind_and_clip():
    from ikmr_cli.evaluate.quality import vertical_summary
    from ikmr_cli.evaluate.report import vertical_rows

    clips = [{"id": "cmu__jump", "frames": 100}, {"id": "cmu__run", "frames": 100}, {"id": "studio__walk", "frames": 50}]
    teacher = {"cmu__jump": _clip(1.2, 20, 0.1), "cmu__run": _clip(1.1, 12, 0.3), "studio__walk": _clip(1.0, 0, None)}
    ours = {"cmu__jump": _clip(0.6, 10, 0.5, 4.0), "cmu__run": _clip(0.3, 2, None, 6.0),
            "studio__walk": _clip(0.9, 0, None, 1.0)}
    quality = [SimpleNamespace(method=n, per_clip=p, vertical=vertical_summary(p, [], None))
               for n, p in (("IK (mink)", teacher), ("net", ours))]
    assert quality[1].vertical["range_ratio_within"] == 1 / 3 and quality[1].vertical["flight_frames"] == 12
    assert quality[1].vertical["floor_range_ratio_within"] == 1 / 3  # 0.9, 0.45, 1.35
    assert quality[0].vertical["ballistic_residual_g"] == (0.1 * 18 + 0.3 * 10) / 28
    text = "\n".join(vertical_rows(SimpleNamespace(clips=clips, quality=quality)))
    assert "| net | cmu | 2 | 0.20 | 0.30-0.60 | 1.10-1.20 | 12 / 32 | 6.0 | 0.50 / 0.17 |" in text
    assert "| net | studio | 1 | 0.20 | 0.90 | 1.00 | 0 / 0 | 1.0 | — / — |" in text
    assert "| net | cmu__jump | 0.200 | 0.60 | 1.20 | 10 / 20 | 4.0 | 0.50 / 0.10 |" in text
