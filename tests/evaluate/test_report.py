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
