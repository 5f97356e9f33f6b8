"""Plots of a checked trajectory: each joint against its limits, and torque ratios over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ikmr_cli.files import save_figure
from ikmr_cli.physics.checks import CheckReport
from ikmr_cli.robot.g1 import G1Spec
from ikmr_cli.robot.motion import RobotMotion

COLS = 6


def plot_report(motion: RobotMotion, report: CheckReport, spec: G1Spec, out: str | Path) -> Path:
    """Write a PNG: 29 joint panels (angle, limits, frames outside in red) above a heat map of
    |torque| / effort limit per joint over time (ratios above 1 are infeasible)."""
    out = Path(out)
    t = np.arange(motion.num_frames) / motion.fps
    rows = -(-len(spec.joint_names) // COLS)
    fig = Figure(figsize=(3.0 * COLS, 2.0 * rows + 3.5))
    grid = fig.add_gridspec(
        rows + 2, COLS, hspace=0.6, wspace=0.25, left=0.08, right=0.97, top=0.95, bottom=0.05
    )
    for j, name in enumerate(spec.joint_names):
        ax = fig.add_subplot(grid[j // COLS, j % COLS])
        q = motion.dof_pos[:, j]
        ax.plot(t, q, lw=0.8, color="tab:blue")
        ax.axhline(spec.lower[j], color="k", ls="--", lw=0.6)
        ax.axhline(spec.upper[j], color="k", ls="--", lw=0.6)
        outside = (q < spec.lower[j]) | (q > spec.upper[j])
        if outside.any():
            ax.plot(t[outside], q[outside], ".", ms=2, color="tab:red")
        ax.set_title(name.removesuffix("_joint"), fontsize=7)
        ax.tick_params(labelsize=6)
    ax = fig.add_subplot(grid[rows:, :])
    if "torque" in report.series:
        ratio = np.abs(report.series["torque"]) / spec.effort_limit
        extent = (0.0, t[-1] if len(t) else 1.0, len(spec.joint_names) - 0.5, -0.5)
        image = ax.imshow(
            ratio.T, aspect="auto", extent=extent, cmap="magma", vmin=0.0, vmax=max(1.0, ratio.max())
        )
        ax.set_yticks(
            range(len(spec.joint_names)), [n.removesuffix("_joint") for n in spec.joint_names], fontsize=5
        )
        fig.colorbar(image, ax=ax, label="|torque| / effort limit")
    ax.set_xlabel("time (s)")
    ax.set_title("torque ratio (inverse dynamics, base wrench carried by the feet)", fontsize=8)
    verdict = "PASS" if report.passed else "FAIL"
    fig.suptitle(f"{Path(report.source).name or 'trajectory'}: {verdict}", fontsize=10)
    save_figure(out, fig)
    return out
