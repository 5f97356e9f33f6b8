"""``ikmr validate``: MuJoCo feasibility report for native trajectory files or folders of them."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ikmr_cli.cli.app import app, reported
from ikmr_cli.physics.checks import CheckThresholds

D = CheckThresholds()


@app.command()
def validate(
    paths: list[Path] = typer.Argument(..., help="Native trajectory NPZ files or folders of them."),
    as_json: bool = typer.Option(False, "--json", help="Print the reports as JSON instead of tables."),
    plot: Path | None = typer.Option(
        None, "--plot", help="PNG of joints vs limits and torque ratios (per file)."
    ),
    robot_xml: Path | None = typer.Option(None, "--robot-xml", help="Another G1 MJCF with the same joints."),
    limit_tol: float = typer.Option(D.limit_tol, help="rad beyond a joint range counted as outside."),
    vel_scale: float = typer.Option(D.vel_scale, help="Allowed fraction of each motor's velocity limit."),
    torque_scale: float = typer.Option(D.torque_scale, help="Allowed fraction of each motor's effort limit."),
    self_depth: float = typer.Option(D.self_depth, help="m of capsule overlap counted as self-collision."),
    ground_depth: float = typer.Option(D.ground_depth, help="m below the floor counted as penetration."),
    contact_band: float = typer.Option(
        D.contact_band, help="m above the floor that still counts as contact."
    ),
    contact_vz: float = typer.Option(
        D.contact_vz, help="m/s of vertical sole speed above which it is not contact."
    ),
    stance_speed: float = typer.Option(
        D.stance_speed, help="m/s of a touching foot's contact point below which it starts to stand."
    ),
    release_speed: float = typer.Option(
        D.release_speed, help="m/s of a standing foot's contact point above which it swings."
    ),
    min_phase_s: float = typer.Option(
        D.min_phase_s, help="s: shorter stances, and shorter touching swings between stances, do not count."
    ),
    max_flight_s: float = typer.Option(
        D.max_flight_s, help="s without ground contact, off a ballistic arc, counted as floating."
    ),
    ballistic_tol: float = typer.Option(
        D.ballistic_tol, help="|a_z + g| / g of the centre of mass up to which a time off the floor is a flight."
    ),
    skate_cm_s: float = typer.Option(D.skate_cm_s, help="cm/s mean sliding speed of the standing feet."),
    jump_rad: float = typer.Option(D.jump_rad, help="rad per frame: a larger joint step is a discontinuity."),
    jump_m: float = typer.Option(D.jump_m, help="m per frame: a larger root step is a discontinuity."),
    quat_tol: float = typer.Option(D.quat_tol, help="Allowed | |q| - 1 | of the root quaternion."),
    friction: float = typer.Option(D.friction, help="Sole/floor friction coefficient of the floor forces."),
    residual_bw: float = typer.Option(
        D.residual_bw, help="Body weights of base wrench the floor cannot supply above which a frame is infeasible."
    ),
    infeasible_frac: float = typer.Option(
        D.infeasible_frac, help="Fraction of infeasible frames above which dynamic_feasibility fails."
    ),
) -> None:
    """Check trajectories for joint limits, speed, torque, collisions, ground contact, foot stance and glitches.

    Exit status 0 when all pass, 1 when any check fails, 2 when an input cannot be read.
    """
    from ikmr_cli.physics.plots import plot_report
    from ikmr_cli.physics.validate import validate_paths
    from ikmr_cli.robot.g1 import load_spec

    thresholds = CheckThresholds(
        limit_tol=limit_tol, vel_scale=vel_scale, torque_scale=torque_scale, self_depth=self_depth,
        ground_depth=ground_depth, contact_band=contact_band, contact_vz=contact_vz, stance_speed=stance_speed,
        release_speed=release_speed, min_phase_s=min_phase_s, max_flight_s=max_flight_s,
        ballistic_tol=ballistic_tol, skate_cm_s=skate_cm_s, jump_rad=jump_rad, jump_m=jump_m, quat_tol=quat_tol,
        friction=friction, residual_bw=residual_bw, infeasible_frac=infeasible_frac,
    )  # fmt: skip
    with reported():
        result = validate_paths(list(paths), thresholds, xml=robot_xml)
    if as_json:
        typer.echo(json.dumps(result.to_dict(), indent=1))
    else:
        for o in result.outcomes:
            typer.echo(f"ERROR {o.error}" if o.error else f"== {o.path}\n{o.report.table()}")
        if len(result.outcomes) > 1 or result.skipped:
            typer.echo(result.summary())
    if plot is not None:
        readable = [o for o in result.outcomes if o.report]
        with reported():
            spec = load_spec(robot_xml)
            for o in readable:
                out = plot if len(readable) == 1 else plot.with_name(f"{plot.stem}_{o.path.stem}{plot.suffix}")
                plot_report(o.motion, o.report, spec, out)
                typer.echo(f"plot: {out}", err=as_json)
    raise typer.Exit(result.exit_code)
