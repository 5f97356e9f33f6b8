"""``--engine ray`` against local mode on one local Ray of 2 CPUs: the same files and records, broken
files named, reruns skip, a SIGKILLed driver's rerun completes every file once; pairs and track too."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
import ray
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.cluster import Engine
from ikmr_cli.io.native import read_native, write_native
from ikmr_cli.model.checkpoint import save_checkpoint
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.physics.track_dataset import track_dataset
from ikmr_cli.pipeline.convert import ConvertOptions, convert_dataset
from ikmr_cli.pipeline.manifest import MANIFEST_NAME
from ikmr_cli.robot.g1 import DOF_ORDER, load_mj_model
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.teacher.pairs import build_pairs

CLIPS = ("amp_humanoid_run_poses.npz", "cmu_09_06_poses.npz", "amp_humanoid_walk_poses.npz",
         "cmu_02_02_poses.npz", "cmu_02_01_walk_poses.npz", "cmu_03_02_poses.npz")
RAY = Engine("ray")
# what a record says about its file; ``seconds`` aside, identical in both modes
SAME = ("source", "status", "frames", "outputs", "checkpoint", "options", "error", "checks", "fallback")


@pytest.fixture(scope="module", autouse=True)
def local_ray() -> None:
    """One local Ray of 2 CPUs for the module: the converter uses a Ray this process has connected."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "rand.safetensors", IKMR(), window=64, overlap=16)


def _src(motions_dir: Path, root: Path, names: tuple[str, ...] = CLIPS) -> Path:
    for i, name in enumerate(names):
        link = root / f"S{i % 2}" / name
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(motions_dir / "amass_like" / name)
    return root


def _records(out: Path) -> dict[str, dict]:
    path = out / MANIFEST_NAME
    lines = path.read_text().splitlines() if path.exists() else []
    return {r["source"]: r for r in (json.loads(x) for x in lines if x.endswith("}"))}


def _files(out: Path) -> list[str]:
    return sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and p.name != MANIFEST_NAME)


def _same_outputs(a: Path, b: Path) -> None:
    """The same files, byte for byte (a clip's outputs are a function of the clip alone)."""
    assert _files(a) == _files(b)
    for name in _files(a):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_ray_equals_local_names_broken_files_and_a_rerun_skips(motions_dir: Path, checkpoint: Path,
                                                                tmp_path: Path) -> None:
    src = _src(motions_dir, tmp_path / "src", CLIPS[:4])
    (src / "S0" / "garbage_poses.npz").write_bytes(b"not a zip at all")
    np.savez(src / "S1" / "nokeys_poses.npz", foo=np.zeros(3))
    base = ["convert", str(src), "--checkpoint", str(checkpoint), "--no-progress", "--batch", "8",
            "--format", "npz,beyondmimic,csv"]
    runs = {}
    for engine in ("local", "ray"):
        out = tmp_path / engine
        res = CliRunner().invoke(app, [*base[:2], str(out), *base[2:], "--engine", engine])
        assert res.exit_code == 1, res.output  # two files failed: exit 1 in both modes
        assert "garbage_poses.npz" in res.output and "nokeys_poses.npz" in res.output
        runs[engine] = out
    _same_outputs(runs["local"], runs["ray"])
    local, remote = _records(runs["local"]), _records(runs["ray"])
    assert sorted(local) == sorted(remote) and len(local) == 6
    for source, rec in local.items():
        assert {k: rec[k] for k in SAME} == {k: remote[source][k] for k in SAME}, source
        assert (rec["guard"] is None) == (remote[source]["guard"] is None)
    failed = {s: r["error"] for s, r in remote.items() if r["status"] == "failed"}
    assert set(failed) == {"S0/garbage_poses.npz", "S1/nokeys_poses.npz"}
    assert all(str(src / s) in e and "\n" not in e for s, e in failed.items())

    stamps = {p: p.stat().st_mtime_ns for p in runs["ray"].rglob("*") if p.is_file() and p.name != MANIFEST_NAME}
    opts = ConvertOptions(checkpoint=checkpoint, progress=False, batch=8, formats=("npz", "beyondmimic", "csv"),
                          engine=RAY)
    again = convert_dataset(src, runs["ray"], opts, echo=lambda _: None)
    assert (again.ok, again.failed, again.skipped) == (0, 2, 4)
    assert stamps == {p: p.stat().st_mtime_ns for p in stamps}


def test_the_network_in_the_tasks_or_in_an_actor_writes_the_same_bytes(motions_dir: Path, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """On a CPU each task converts whole files with its own copy of the network; with GPUs the network
    serves the tasks from actors (run here on the CPU): the same files, byte for byte (the shipped
    model: a random one's output hides the rounding that batch sizes bring)."""
    src = _src(motions_dir, tmp_path / "src", CLIPS[:3])
    opts = ConvertOptions(progress=False, batch=16, formats=("npz", "beyondmimic"), engine=RAY)
    assert convert_dataset(src, tmp_path / "tasks", opts, echo=lambda _: None).ok == 3
    monkeypatch.setattr(ConvertOptions, "model_in_workers", property(lambda _: False))
    assert convert_dataset(src, tmp_path / "actors", opts, echo=lambda _: None).ok == 3
    _same_outputs(tmp_path / "tasks", tmp_path / "actors")
    assert len(_files(tmp_path / "tasks")) == 6


def test_teacher_methods_pairs_and_track_on_ray_equal_local(motions_dir: Path, tmp_path: Path) -> None:
    src = _src(motions_dir, tmp_path / "src", CLIPS[:2])
    (src / "S0" / "bad_poses.npz").write_bytes(b"garbage")
    outs = {}
    for engine in (Engine(), RAY):
        out = tmp_path / f"direct_{engine.kind}"
        s = convert_dataset(src, out, ConvertOptions(method="direct", progress=False, engine=engine),
                            echo=lambda _: None)
        assert (s.ok, s.failed) == (2, 1)
        outs[engine.kind] = out
    _same_outputs(outs["local"], outs["ray"])

    pairs = {engine.kind: build_pairs(src, tmp_path / f"pairs_{engine.kind}", fps=30.0, engine=engine)
             for engine in (Engine(), RAY)}
    assert [p.name for p, _ in pairs["ray"].failed] == ["bad_poses.npz"] and pairs["ray"].clips == 2
    for name in ("S0__amp_humanoid_run_poses", "S1__cmu_09_06_poses"):
        with np.load(tmp_path / "pairs_local" / f"{name}.npz") as a, np.load(tmp_path / "pairs_ray" / f"{name}.npz") as b:
            np.testing.assert_allclose(a["robot_dof_pos"], b["robot_dof_pos"], atol=1e-5)
    assert build_pairs(src, tmp_path / "pairs_ray", fps=30.0, engine=RAY).skipped == 2  # the rerun skips

    model = load_mj_model()
    qpos = model.key("home").qpos
    joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in DOF_ORDER]
    home = RobotMotion(30.0, np.tile(qpos[:3], (15, 1)), np.tile(qpos[3:7], (15, 1)),
                       np.tile(qpos[model.jnt_qposadr[joints]], (15, 1)))
    write_native(tmp_path / "refs" / "home.npz", home, provenance={"source": "test", "ikmr_version": "test", "checkpoint_sha256": "none"})
    (tmp_path / "refs" / "broken.npz").write_bytes(b"not an npz")
    tracked = {engine.kind: track_dataset(tmp_path / "refs", tmp_path / f"track_{engine.kind}", engine=engine)
               for engine in (Engine(), RAY)}
    assert [p.name for p, _ in tracked["ray"].failed] == ["broken.npz"]
    assert [r["id"] for r in tracked["ray"].records] == ["home"]
    a, _ = read_native(tmp_path / "track_local" / "home.npz")
    b, _ = read_native(tmp_path / "track_ray" / "home.npz")
    np.testing.assert_allclose(a.dof_pos, b.dof_pos, atol=1e-5)


def _descendants(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    kids = [int(c) for c in path.read_text().split()] if path.exists() else []
    return kids + [g for k in kids for g in _descendants(k)]


def _alive(pid: int) -> bool:
    try:  # the process may end between any two looks at /proc
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[-1].split()[0] != "Z"
    except OSError:
        return False


def _name(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
    except OSError:
        return ""


def test_a_killed_driver_leaves_no_partial_file_and_the_rerun_completes_every_file_once(
        motions_dir: Path, checkpoint: Path, tmp_path: Path) -> None:
    """SIGKILL to a driver that started its own local Ray, once its first record is written: no
    output is partial, the tasks and the model actor go with it, and a rerun converts each file once."""
    src, out = _src(motions_dir, tmp_path / "src"), tmp_path / "out"
    cmd = [sys.executable, "-c", "from ikmr_cli.cli import main; main()", "convert", str(src), str(out),
           "--checkpoint", str(checkpoint), "--batch", "1", "--workers", "2", "--no-progress",
           "--format", "npz,beyondmimic", "--engine", "ray"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 240
    while not _records(out) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    ray_procs = _descendants(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    agents = [p for p in ray_procs if _name(p) in ("ray::DashboardAgent", "ray::RuntimeEnvAgent")]
    workers = [p for p in ray_procs if p not in agents]  # the tasks, the actor, raylet, GCS
    deadline = time.monotonic() + 20
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert workers and not [p for p in workers if _alive(p)]  # nothing is left writing
    for p in agents:  # Ray's idle node agents can outlive a SIGKILLed driver (docs/cluster.md)
        if _alive(p):
            os.kill(p, signal.SIGKILL)
    done_before = set(_records(out))
    assert 1 <= len(done_before) < len(CLIPS)
    for p in out.rglob("*.npz"):  # whatever is there under its own name is whole
        if not p.name.startswith("."):
            with np.load(p, allow_pickle=False) as z:
                assert all(z[k].size for k in z.files), p
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")
              and p.name != MANIFEST_NAME}

    opts = ConvertOptions(checkpoint=checkpoint, batch=1, progress=False, formats=("npz", "beyondmimic"), engine=RAY)
    rerun = convert_dataset(src, out, opts, echo=lambda _: None)
    assert (rerun.ok, rerun.failed, rerun.skipped) == (len(CLIPS) - len(done_before), 0, len(done_before))
    lines = (out / MANIFEST_NAME).read_text().splitlines()
    assert sorted(json.loads(x)["source"] for x in lines) == sorted(f"S{i % 2}/{n}" for i, n in enumerate(CLIPS))
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]
    for p, ns in stamps.items():  # finished files were not redone
        if str(p.relative_to(out)).replace(".beyondmimic", "") in done_before:
            assert p.stat().st_mtime_ns == ns
    clean = tmp_path / "clean"
    local = ConvertOptions(checkpoint=checkpoint, batch=1, progress=False, formats=("npz", "beyondmimic"))
    assert convert_dataset(src, clean, local, echo=lambda _: None).ok == len(CLIPS)
    _same_outputs(out, clean)


def test_cuda_on_a_cluster_without_gpus_is_one_clear_error(motions_dir: Path, checkpoint: Path,
                                                            tmp_path: Path) -> None:
    """The driver needs no GPU of its own with ``--engine ray``; the cluster does."""
    if ray.cluster_resources().get("GPU"):
        pytest.skip("this Ray has a GPU")
    src = _src(motions_dir, tmp_path / "src", CLIPS[:1])
    res = CliRunner().invoke(app, ["convert", str(src), str(tmp_path / "out"), "--checkpoint", str(checkpoint),
                                   "--no-progress", "--engine", "ray", "--device", "cuda"])
    assert res.exit_code == 2 and "the Ray cluster has no GPU" in res.output, res.output
    assert not _records(tmp_path / "out")
