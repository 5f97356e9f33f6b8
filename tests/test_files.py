"""The file primitives: npz writes of fixed bytes, and entries mapped from the file read as loaded."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from ikmr_cli import files
from ikmr_cli.files import ZIP_EPOCH, NpzReadError, open_npz, save_npz


def _arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {"poses": rng.normal(size=(50, 156)), "trans": rng.normal(size=(50, 3)).astype(np.float32),
            "fortran": np.asfortranarray(rng.normal(size=(7, 5))), "empty": np.zeros((0, 3)),
            "name": np.array("walk", dtype=np.str_)}


def test_save_npz_bytes_depend_on_the_arrays_alone(tmp_path) -> None:
    save_npz(tmp_path / "a.npz", _arrays())
    save_npz(tmp_path / "b.npz", _arrays())
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with np.load(tmp_path / "a.npz") as npz:
        for key, value in _arrays().items():
            np.testing.assert_array_equal(npz[key], value)


def _zipfile_npz(arrays: dict[str, np.ndarray]) -> bytes:
    """The npz of ``zipfile`` and ``np.lib.format``: stored entries opened with ``force_zip64``."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, value in arrays.items():
            with zf.open(zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_EPOCH), "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return buffer.getvalue()


def _odd_arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(1)
    return {**_arrays(), "strided": rng.normal(size=(20, 10))[::3, ::2], "mask": rng.normal(size=(9, 2)) > 0,
            "big_endian": np.arange(7, dtype=">i4"), "scalar": np.float64(3.0), "names": np.array(["ab", "cde"]),
            "record": np.zeros(3, dtype=[("a", "<f4"), ("b", "<i8", (2,))]), "caf\u00e9": np.arange(3),
            "wide": np.zeros((1,) * 30), "list": [1.0, 2.0]}


@pytest.mark.parametrize("zip64_past", [None, 100, 3000])
def test_save_npz_writes_the_bytes_of_zipfile_and_numpy(tmp_path, monkeypatch, zip64_past: int | None) -> None:
    """Record for record what ``zipfile`` and ``np.lib.format`` write, also where the central directory
    and the end record need ZIP64 (their limits lowered to reach it)."""
    if zip64_past is not None:
        monkeypatch.setattr(zipfile, "ZIP64_LIMIT", zip64_past)
        monkeypatch.setattr(files, "_ZIP64_LIMIT", zip64_past)
    for arrays in (_odd_arrays(), {}, {"one": np.arange(4.0)}):
        save_npz(tmp_path / "a.npz", arrays)
        assert (tmp_path / "a.npz").read_bytes() == _zipfile_npz(arrays)


def test_save_npz_refuses_object_arrays(tmp_path) -> None:
    with pytest.raises(ValueError, match="allow_pickle"):
        save_npz(tmp_path / "a.npz", {"objects": np.array([None, 1])})
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("compressed", [False, True])
def test_mapped_entries_read_as_loaded(tmp_path, compressed: bool) -> None:
    path = tmp_path / "clip.npz"
    (np.savez_compressed if compressed else np.savez)(path, **_arrays())
    with open_npz(path) as npz:
        for key, value in _arrays().items():
            got = npz.mapped(key)
            assert got.dtype == value.dtype and got.shape == value.shape
            np.testing.assert_array_equal(got, value)
        np.testing.assert_array_equal(npz.mapped("poses")[::4, :66], _arrays()["poses"][::4, :66])
        with pytest.raises(NpzReadError, match="missing key 'nothing'"):
            npz.mapped("nothing")


def test_an_entry_cut_out_of_the_file_is_named(tmp_path) -> None:
    """The entry's data cut from the middle of the archive: one error naming the file, whether opening
    the archive or mapping the entry finds it."""
    path = tmp_path / "cut.npz"
    np.savez(path, poses=np.zeros((1000, 156)))
    data = path.read_bytes()
    path.write_bytes(data[:200] + data[-200:])
    with pytest.raises(NpzReadError, match="cut.npz"), open_npz(path) as npz:
        npz.mapped("poses")


@pytest.mark.parametrize("compressed", [False, True])
def test_entries_read_as_numpy_loads_them(tmp_path, compressed: bool) -> None:
    """Every entry as ``np.load`` gives it: dtype, shape, values and memory order (headers numpy's own
    parser reads too: a record dtype, a Fortran-ordered array)."""
    path = tmp_path / "odd.npz"
    (np.savez_compressed if compressed else np.savez)(path, **_odd_arrays())
    with open_npz(path) as npz, np.load(path) as want:
        assert npz.files == want.files
        for key in want.files:
            got, ref = npz[key], want[key]
            assert got.dtype == ref.dtype and got.shape == ref.shape and got.flags.f_contiguous == ref.flags.f_contiguous
            assert got.flags.writeable
            np.testing.assert_array_equal(got, ref)


def test_a_corrupt_entry_fails_its_crc(tmp_path) -> None:
    """A flipped byte in an entry's data: reading the entry names the file and the CRC; a mapped read
    (no CRC) still gives the entry."""
    path = tmp_path / "flip.npz"
    np.savez(path, poses=np.zeros((100, 156)), trans=np.zeros((100, 3)))
    data = bytearray(path.read_bytes())
    data[2000] ^= 0xFF
    path.write_bytes(bytes(data))
    with open_npz(path) as npz:
        with pytest.raises(NpzReadError, match=r"flip.npz: unreadable .npz entry 'poses' .*CRC"):
            npz["poses"]
        assert npz.mapped("poses").shape == (100, 156)
        np.testing.assert_array_equal(npz["trans"], np.zeros((100, 3)))
