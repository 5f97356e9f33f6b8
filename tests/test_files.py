"""The file primitives: npz writes of fixed bytes, and entries mapped from the file read as loaded."""

from __future__ import annotations

import numpy as np
import pytest

from ikmr_cli.files import NpzReadError, open_npz, save_npz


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
