"""``ikmr convert`` as a user runs it: exit codes, Ctrl-C, and a SIGKILL mid-run followed by a rerun."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.files import atomic
from ikmr_cli.model.checkpoint import save_checkpoint
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.pipeline.convert import ConvertOptions, convert_dataset
from ikmr_cli.pipeline.manifest import MANIFEST_NAME
from ikmr_cli.pipeline.outputs import ClipWriter

CLIPS = ("amp_humanoid_run_poses.npz", "cmu_09_06_poses.npz", "amp_humanoid_walk_poses.npz",
         "cmu_02_02_poses.npz", "cmu_02_01_walk_poses.npz")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "rand.safetensors", IKMR(), window=64, overlap=16)


def _src(motions_dir: Path, root: Path, names: tuple[str, ...] = CLIPS) -> Path:
    for i, name in enumerate(names):
        link = root / f"S{i % 2}" / name  # two subject folders: the output must mirror them
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(motions_dir / "amass_like" / name)
    return root


def _records(out: Path) -> list[dict]:
    path = out / MANIFEST_NAME
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]


def test_exit_codes_and_failure_names(motions_dir: Path, checkpoint: Path, tmp_path: Path) -> None:
    src = _src(motions_dir, tmp_path / "src", CLIPS[:2])
    runner = CliRunner()
    args = ["convert", str(src), str(tmp_path / "out"), "--checkpoint", str(checkpoint), "--no-progress"]
    ok = runner.invoke(app, args)
    assert ok.exit_code == 0, ok.output
    assert "files ok" in ok.output and "frames/s" in ok.output
    (src / "S0" / "broken_poses.npz").write_bytes(b"\x00" * 10)
    bad = runner.invoke(app, args)
    assert bad.exit_code == 1
    assert "broken_poses.npz" in bad.output and "files skipped" in bad.output
    refused = runner.invoke(app, [*args, "--format", "npz,fbx"])
    assert refused.exit_code == 2 and "fbx" in refused.output


def _convert_cmd(src: Path, out: Path, checkpoint: Path) -> list[str]:
    return [sys.executable, "-c", "from ikmr_cli.cli import main; main()", "convert", str(src), str(out),
            "--checkpoint", str(checkpoint), "--batch", "1", "--workers", "1", "--no-progress",
            "--format", "npz,beyondmimic"]


def _children(pid: int) -> list[int]:
    """Child processes of ``pid`` (Linux /proc)."""
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[-1].split()[0] != "Z"


def test_ctrl_c_stops_cleanly_and_a_rerun_finishes(motions_dir: Path, checkpoint: Path, tmp_path: Path) -> None:
    """SIGINT to the process group (what a terminal's Ctrl-C sends): exit 130 with a message, every
    record a finished file, no temporary file, no worker left; the rerun converts the rest."""
    src, out = _src(motions_dir, tmp_path / "src"), tmp_path / "out"
    proc = subprocess.Popen(_convert_cmd(src, out, checkpoint), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + 240
    while not _records(out) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    workers = _children(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before Ctrl-C arrived")
    assert proc.returncode == 130, err.decode()[-2000:]
    assert "interrupted" in err.decode() and "Traceback" not in err.decode()
    done = _records(out)
    assert done and all(r["status"] == "ok" for r in done)
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [w for w in workers if _alive(w)]
    rerun = subprocess.run(_convert_cmd(src, out, checkpoint), capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert sorted(r["source"] for r in _records(out)) == sorted(f"S{i % 2}/{n}" for i, n in enumerate(CLIPS))


def _files(out: Path) -> list[str]:
    """Every output file under ``out`` (the manifest aside), relative to it."""
    return sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and p.name != MANIFEST_NAME)


def test_sigkill_then_rerun_finishes_every_clip_once(motions_dir: Path, checkpoint: Path, tmp_path: Path) -> None:
    src, out = _src(motions_dir, tmp_path / "src"), tmp_path / "out"
    proc = subprocess.Popen(_convert_cmd(src, out, checkpoint), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    while not _records(out) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    workers = _children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert workers and not [w for w in workers if _alive(w)]  # the worker processes went with it
    done_before = {r["source"] for r in _records(out)}
    assert 1 <= len(done_before) < len(CLIPS)  # killed mid-run
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")
              and p.name != MANIFEST_NAME}

    rerun = subprocess.run(_convert_cmd(src, out, checkpoint), capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    records = _records(out)
    assert sorted(r["source"] for r in records) == sorted(f"S{i % 2}/{n}" for i, n in enumerate(CLIPS))
    assert all(r["status"] == "ok" for r in records)
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]  # no temporary or partial files
    for p, ns in stamps.items():  # finished files were not redone
        if str(p.relative_to(out)).replace(".beyondmimic", "") in done_before:
            assert p.stat().st_mtime_ns == ns

    clean = tmp_path / "clean"  # in this process, uninterrupted, other batches and workers: the same bytes
    opts = ConvertOptions(checkpoint=checkpoint, batch=64, workers=2, progress=False, formats=("npz", "beyondmimic"))
    assert convert_dataset(src, clean, opts, echo=lambda _: None).ok == len(CLIPS)
    assert _files(out) == _files(clean) and len(_files(out)) == 2 * len(CLIPS)
    for name in _files(out):
        assert (out / name).read_bytes() == (clean / name).read_bytes(), name


@pytest.mark.parametrize("refine", [False, True], ids=["unrefined", "refined"])
def test_a_clip_is_written_alone_as_inside_its_folder(tmp_path: Path, refine: bool) -> None:
    """A clip's files are a function of the clip alone: converted on its own (one worker, one window a
    model call) and among the others of its folder (two workers; short clips, so that model calls
    hold windows of several clips and a worker finishes several at once), byte for byte. The shipped
    model: a random one's output hides the rounding that batch sizes bring."""
    from ikmr_cli.synth.dataset import synthesize_dataset

    clips = synthesize_dataset(tmp_path / "src", n_clips=10, seed=5, minutes=0.5).files
    opts = ConvertOptions(progress=False, formats=("npz", "beyondmimic"), refine=refine)
    folder = tmp_path / "folder"
    assert convert_dataset(tmp_path / "src", folder, replace(opts, batch=256, workers=2),
                           echo=lambda _: None).ok == len(clips)
    for clip in clips[::3]:
        alone = tmp_path / "alone" / clip.stem
        assert convert_dataset(clip, alone, replace(opts, batch=1, workers=1), echo=lambda _: None).ok == 1
        assert len(_files(alone)) == 2
        for name in _files(alone):
            twin = folder / clip.parent.relative_to(tmp_path / "src") / name
            assert (alone / name).read_bytes() == twin.read_bytes(), name


def test_asf_option_reaches_the_reader(motions_dir: Path, tmp_path: Path) -> None:
    """An .amc away from its subject's .asf fails by name without --asf and converts with it (method
    direct: the reader options travel to the teacher's worker processes too)."""
    src = tmp_path / "src"
    src.mkdir()
    amc = src / "02_02.amc"
    amc.write_bytes((motions_dir / "cmu_asf_amc" / "02" / "02_02.amc").read_bytes())
    base = ["convert", str(src), "--method", "direct", "--workers", "1", "--no-progress"]
    bad = CliRunner().invoke(app, [*base[:2], str(tmp_path / "out1"), *base[2:]])
    assert bad.exit_code == 1 and "02_02.amc" in bad.output
    asf = str(motions_dir / "cmu_asf_amc" / "02" / "02.asf")
    ok = CliRunner().invoke(app, [*base[:2], str(tmp_path / "out2"), *base[2:], "--asf", asf])
    assert ok.exit_code == 0, ok.output
    assert (tmp_path / "out2" / "02_02.npz").is_file()


@pytest.mark.parametrize("method", ["direct", "ikmr"])
def test_a_full_disk_ends_with_one_line_and_a_rerun_resumes(motions_dir: Path, checkpoint: Path, tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch, method: str) -> None:
    """The writer hits ENOSPC from the second file on: no new clip starts, one line says what failed, how
    many files are done and what to do, exit 1, every manifest line whole; the rerun converts the rest."""
    src, out = _src(motions_dir, tmp_path / "src", CLIPS[:3]), tmp_path / "out"
    args = ["convert", str(src), str(out), "--method", method, "--checkpoint", str(checkpoint), "--workers", "1",
            "--no-progress"]
    real_write, calls = ClipWriter.write, []

    def write(self: ClipWriter, fmt: str, path: Path) -> None:
        calls.append(path)  # forked workers inherit the patch (ikmr); the teacher writes here (direct)
        if len(calls) > 1:
            with atomic(path):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_write(self, fmt, path)

    monkeypatch.setattr(ClipWriter, "write", write)
    full = CliRunner().invoke(app, args)
    assert full.exit_code == 1, full.output
    assert "Traceback" not in full.output and full.output.count("error:") == 1
    line = next(line for line in full.output.splitlines() if line.startswith("error:"))
    assert os.strerror(errno.ENOSPC) in line and "free space and rerun to resume" in line
    assert "1 of 3 files are done" in line  # the first file's record is kept, also from a worker's group
    text = (out / MANIFEST_NAME).read_text()
    assert [json.loads(x)["status"] for x in text.splitlines()] == ["ok"] and text.endswith("\n")
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]
    monkeypatch.undo()
    rerun = CliRunner().invoke(app, args)
    assert rerun.exit_code == 0, rerun.output
    assert sorted(r["source"] for r in _records(out) if r["status"] == "ok") == sorted(
        f"S{i % 2}/{n}" for i, n in enumerate(CLIPS[:3]))


def test_repeated_and_comma_separated_formats_mean_the_same_without_a_bar(motions_dir: Path, tmp_path: Path) -> None:
    src = _src(motions_dir, tmp_path / "src", CLIPS[:1])
    base = ["convert", str(src), "--method", "direct", "--workers", "1", "--no-progress"]
    for name, fmts in (("repeated", ["--format", "npz", "--format", "csv"]), ("comma", ["--format", "npz,csv"])):
        res = CliRunner().invoke(app, [*base[:2], str(tmp_path / name), *base[2:], *fmts])
        assert res.exit_code == 0, res.output
        assert "direct:" not in res.output and "clip/s" not in res.output  # --no-progress: no per-clip bar either
        assert sorted(p.name for p in (tmp_path / name / "S0").iterdir()) == [
            "amp_humanoid_run_poses.csv", "amp_humanoid_run_poses.npz"]


def test_links_that_lead_nowhere_are_reported_and_the_rest_convert(motions_dir: Path, tmp_path: Path) -> None:
    src, out = _src(motions_dir, tmp_path / "src", CLIPS[:1]), tmp_path / "out"
    (src / "S0" / "gone_poses.npz").symlink_to(tmp_path / "nowhere.npz")
    (src / "S0" / "loop_poses.npz").symlink_to(src / "S0" / "loop_poses.npz")
    res = CliRunner().invoke(app, ["convert", str(src), str(out), "--method", "direct", "--workers", "1",
                                   "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "gone_poses.npz: dangling link" in res.output and "loop_poses.npz: link loop" in res.output
    skipped = {r["source"]: r["error"] for r in _records(out) if r["status"] == "skipped"}
    assert set(skipped) == {"S0/gone_poses.npz", "S0/loop_poses.npz"}
    assert "dangling link" in skipped["S0/gone_poses.npz"] and "link loop" in skipped["S0/loop_poses.npz"]
    assert [r["source"] for r in _records(out) if r["status"] == "ok"] == [f"S0/{CLIPS[0]}"]
