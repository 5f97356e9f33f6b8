"""Rest skeleton: the asset equals the facts, gender parsing, betas scaling, a body-model file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ikmr_cli.human import skeleton
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS
from ikmr_cli.human.skeleton import (
    BodyModelError,
    body_height,
    leg_length,
    normalize_gender,
    rest_offsets,
)
from ikmr_cli.paths import SMPL_SKELETON_JSON


@pytest.fixture(scope="module")
def facts(shared_dir):
    return json.loads((shared_dir / "human" / "smpl_skeleton_facts.json").read_text())


@pytest.mark.parametrize("gender", ["neutral", "male", "female"])
def test_offsets_reproduce_the_facts(facts, gender):
    joints = np.asarray(facts[f"rest_joints_{gender}"][:NUM_JOINTS])
    offsets = rest_offsets(gender)
    assert offsets.shape == (NUM_JOINTS, 3)
    np.testing.assert_allclose(offsets[0], joints[0], atol=1e-9)
    np.testing.assert_allclose(offsets[1:], joints[1:] - joints[list(SMPL_PARENTS[1:])], atol=1e-9)
    np.testing.assert_allclose(offsets[1:], np.asarray(facts[f"rest_offsets_{gender}"][1:NUM_JOINTS]), atol=2e-4)


def test_asset_topology_is_the_packages():
    asset = json.loads(SMPL_SKELETON_JSON.read_text())
    assert tuple(asset["joint_names"]) == SMPL_JOINTS
    assert tuple(asset["parents"]) == SMPL_PARENTS


@pytest.mark.parametrize(("raw", "want"), [
    ("neutral", "neutral"), (b"female", "female"), ("Male ", "male"), ("m", "male"), ("F", "female"),
    ("n", "neutral"), (np.array("female"), "female"), (np.array(b"male"), "male"),
])
def test_gender_forms(raw, want):
    assert normalize_gender(raw) == want


@pytest.mark.parametrize("raw", ["robot", "", b"x", 3])
def test_unknown_gender(raw):
    with pytest.raises(ValueError, match="gender"):
        normalize_gender(raw)


def test_gender_changes_the_skeleton():
    assert body_height(rest_offsets("male")) > body_height(rest_offsets("neutral")) > body_height(rest_offsets("female"))


def test_height_and_leg_length_of_the_mean_skeleton(facts):
    joints = np.asarray(facts["rest_joints_neutral"][:NUM_JOINTS])
    idx = {n: i for i, n in enumerate(SMPL_JOINTS)}
    feet = joints[[idx["left_ankle"], idx["right_ankle"], idx["left_foot"], idx["right_foot"]], 1]
    assert body_height(rest_offsets()) == pytest.approx(joints[idx["head"], 1] - feet.min(), abs=1e-9)
    legs = [np.linalg.norm(joints[idx[f"{s}_knee"]] - joints[idx[f"{s}_hip"]])
            + np.linalg.norm(joints[idx[f"{s}_ankle"]] - joints[idx[f"{s}_knee"]]) for s in ("left", "right")]
    assert leg_length(rest_offsets()) == pytest.approx(np.mean(legs), abs=1e-9)
    assert 1.4 < body_height(rest_offsets()) < 1.6 and 0.7 < leg_length(rest_offsets()) < 0.9


def test_betas_scale_the_mean_skeleton_with_one_notice(capsys):
    skeleton._notice_approximation.cache_clear()
    base = rest_offsets("female")
    assert capsys.readouterr().err == ""
    betas = np.zeros(16)
    betas[0], betas[3] = 2.0, 5.0  # only betas[0] sets the stature in the approximation
    tall = rest_offsets("female", betas)
    rest_offsets("female", -betas)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "notice" in err and "approximation" in err
    np.testing.assert_allclose(tall, base * (1.66 + 0.2) / 1.66, atol=1e-12)
    np.testing.assert_allclose(rest_offsets("female", np.zeros(10)), base)
    with pytest.raises(ValueError, match="stature"):
        rest_offsets("neutral", [-20.0])
    with pytest.raises(ValueError, match="NaN"):
        rest_offsets("neutral", [np.nan])


def _fake_model(rng: np.random.Generator, verts: int = 40, joints: int = 52, shapes: int = 10) -> dict:
    regressor = rng.random((joints, verts))
    regressor /= regressor.sum(axis=1, keepdims=True)
    return {"J_regressor": regressor, "v_template": rng.normal(size=(verts, 3)),
            "shapedirs": rng.normal(scale=0.01, size=(verts, 3, shapes)), "f": np.zeros((5, 3), np.int32)}


def test_body_model_gives_the_regressed_joints(tmp_path):
    model = _fake_model(np.random.default_rng(0))
    np.savez(tmp_path / "model.npz", **model)
    betas = np.linspace(-1.5, 2.0, 16)  # longer than the model's 10 shape directions: the rest is dropped
    joints = model["J_regressor"][:NUM_JOINTS] @ (model["v_template"] + model["shapedirs"] @ betas[:10])
    offsets = rest_offsets("male", betas, body_model=tmp_path / "model.npz")
    np.testing.assert_allclose(offsets[0], joints[0], atol=1e-12)
    np.testing.assert_allclose(offsets[1:], joints[1:] - joints[list(SMPL_PARENTS[1:])], atol=1e-12)
    zero = rest_offsets("male", None, body_model=tmp_path / "model.npz")
    assert not np.allclose(zero, offsets)


def test_body_model_shape_direction_that_scales_the_body(tmp_path):
    """A shape direction equal to the template scales every vertex, so every offset scales alike."""
    model = _fake_model(np.random.default_rng(1))
    model["shapedirs"][..., 0] = model["v_template"]
    np.savez(tmp_path / "scale.npz", **model)
    base = rest_offsets(body_model=tmp_path / "scale.npz")
    np.testing.assert_allclose(rest_offsets(betas=[0.25], body_model=tmp_path / "scale.npz"), 1.25 * base, atol=1e-12)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda m: m.pop("J_regressor"), "lacks 'J_regressor'"),
    (lambda m: m.update(shapedirs=m["shapedirs"][:-1]), "inconsistent shapes"),
    (lambda m: m.update(v_template=np.full((40, 3), np.nan)), "finite"),
    (lambda m: m.update(J_regressor=np.array([None, 1.0], dtype=object)), "pickle"),
])
def test_bad_body_models(tmp_path, edit, message):
    model = _fake_model(np.random.default_rng(2))
    edit(model)
    path = tmp_path / "bad_model.npz"
    np.savez(path, **model)
    with pytest.raises(BodyModelError, match=message) as err:
        rest_offsets(body_model=path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_body_model_not_npz(tmp_path):
    path = tmp_path / "model.pkl"
    path.write_bytes(b"\x80\x04not a zip")
    with pytest.raises(BodyModelError, match="not an .npz"):
        rest_offsets(body_model=path)
    with pytest.raises(BodyModelError, match="no such file"):
        rest_offsets(body_model=tmp_path / "missing.npz")
