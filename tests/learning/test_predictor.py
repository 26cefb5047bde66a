"""The predictor's features, output frame, model file and its errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pinsa.errors import InputError
from pinsa.learning.dataset import load_dataset
from pinsa.learning.features import (
    FeatureSpec,
    decode_output,
    encode_target,
    features,
    highest_excluding,
)
from pinsa.learning.predictor import Predictor, build_network
from pinsa.perception.measure import measure
from pinsa.types import DoughCloud, Plane


def _bump_cloud(centre_xy, peak_xy, n=61):
    g = np.linspace(-0.08, 0.08, n)
    X, Y = np.meshgrid(g + centre_xy[0], g + centre_xy[1])
    Z = 0.01 + 0.03 * np.exp(-((X - peak_xy[0]) ** 2 + (Y - peak_xy[1]) ** 2) / (2 * 0.015**2))
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    return DoughCloud(pts, Plane((0.0, 0.0, 1.0), 0.0), len(pts))


def test_feature_layout_is_the_papers_1227_inputs():
    spec = FeatureSpec()
    assert spec.n_inputs == 1227
    cloud = _bump_cloud((0.01, -0.02), (0.04, -0.02))
    x = features(spec, cloud.points_m, (0.01, -0.02), 0.0, (0.03, -0.01))
    assert x.shape == (1227,) and x.dtype == np.float32
    Z = x[:-2].reshape(35, 35) * spec.height_scale_m
    # yaw 0: the hand frame is the board frame; the bump 3 cm along +x of the centre
    i, j = np.unravel_index(np.argmax(Z), Z.shape)
    assert (i, j) == (17, 20)
    np.testing.assert_allclose(x[-2:] * spec.xy_scale_m, [0.02, 0.01], atol=1e-7)


def test_hand_frame_turns_with_the_yaw():
    """A dough and press turned by 90 degrees with the yaw give the same input."""
    spec = FeatureSpec(frame="hand")
    c = np.array([0.02, 0.01])
    a = _bump_cloud(c, c + np.array([0.03, 0.0]))
    b = _bump_cloud(
        c, c + np.array([0.0, 0.03])
    )  # the same bump, turned 90 degrees about the centre
    xa = features(spec, a.points_m, c, 0.0, c + np.array([0.01, 0.0]))
    xb = features(spec, b.points_m, c, math.pi / 2, c + np.array([0.0, 0.01]))
    np.testing.assert_allclose(xa[-2:], xb[-2:], atol=1e-6)
    Za, Zb = xa[:-2].reshape(35, 35), xb[:-2].reshape(35, 35)
    assert np.unravel_index(np.argmax(Za), Za.shape) == np.unravel_index(np.argmax(Zb), Zb.shape)
    board = FeatureSpec(frame="board")
    xbb = features(board, b.points_m, c, math.pi / 2, c + np.array([0.0, 0.01]))
    assert np.unravel_index(np.argmax(xbb[:-2]), (35, 35)) == (20, 17)


@pytest.mark.parametrize("frame", ["hand", "board"])
def test_encode_decode_round_trip(frame):
    spec = FeatureSpec(frame=frame)
    y = encode_target(spec, (0.05, -0.03), (0.01, 0.02), 0.7)
    np.testing.assert_allclose(decode_output(spec, y, (0.01, 0.02), 0.7), [0.05, -0.03], atol=1e-7)
    # lengths are kept, so the validation error in scaled units is an error in metres
    assert np.hypot(*y) * spec.xy_scale_m == pytest.approx(np.hypot(0.04, -0.05), rel=1e-6)


def test_highest_excluding_skips_the_pressed_disc():
    cloud = _bump_cloud((0.0, 0.0), (0.0, 0.0))
    pts = cloud.points_m.copy()
    second = np.hypot(pts[:, 0] - 0.05, pts[:, 1] + 0.05) < 0.008
    pts[second, 2] += 0.02  # a lower second peak at (0.05, -0.05)
    cloud = DoughCloud(pts, cloud.plane, len(pts))
    assert np.hypot(*measure(cloud).highest_xy_m) < 0.005
    x, y = highest_excluding(cloud, (0.0, 0.0), 0.03)
    assert np.hypot(x - 0.05, y + 0.05) < 0.006


def test_save_load_predict(tmp_path, model_dataset):
    spec = FeatureSpec(prior_radius_m=0.015)
    torch.manual_seed(0)
    net = build_network(spec)
    p = Predictor(net, spec, {"note": "untrained"})
    path = tmp_path / "m.pt"
    p.save(path)
    q = Predictor.load(path)
    assert q.spec == spec and q.info == {"note": "untrained"}
    ds = load_dataset(model_dataset)
    state = measure(ds.cloud(0))
    xy_p = p.predict_next_highest(state, state.highest_xy_m)
    xy_q = q.predict_next_highest(state, state.highest_xy_m)
    assert xy_p == xy_q and all(math.isfinite(v) for v in xy_q)


def test_zero_correction_predicts_the_prior(model_dataset):
    spec = FeatureSpec(model="mlp", prior="excluding", prior_radius_m=0.01)
    net = build_network(spec)
    torch.nn.init.zeros_(net[-1].weight)
    torch.nn.init.zeros_(net[-1].bias)
    state = measure(load_dataset(model_dataset).cloud(0))
    got = Predictor(net, spec).predict_next_highest(state, state.highest_xy_m)
    want = highest_excluding(state.cloud, state.highest_xy_m, 0.01)
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_load_errors_say_how_to_get_a_model(tmp_path):
    with pytest.raises(
        InputError, match="predictor model not found; train one with: pinsa collect"
    ):
        Predictor.load(tmp_path / "none.pt")
    with pytest.raises(InputError, match="no predictor model given"):
        Predictor.load(None)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(InputError, match="not a readable pinsa model"):
        Predictor.load(junk)
    spec = FeatureSpec()
    good = tmp_path / "good.pt"
    Predictor(build_network(spec), spec).save(good)
    doc = torch.load(good, weights_only=True)
    for change, msg in (
        ({"format_version": 99}, "format_version 99 is not supported"),
        ({"kind": "something-else"}, "not a pinsa predictor model"),
        ({"spec": {**doc["spec"], "width": 8}}, "model weights do not fit"),
        ({"spec": {**doc["spec"], "model": "mlp"}}, "model weights do not fit"),
        # a file of the first format (MLP only, no twin) gets a version message, not a misread
        ({"format_version": 1, "kind": "pinsa-next-highest-mlp"}, "format_version 1 is not"),
        ({"twin_params": {"cell_m": "big"}}, "twin_params.cell_m: expected a number"),
        ({"weights_sha256": "0" * 64}, "weights are corrupt"),
        ({"spec": {**doc["spec"], "bogus": 1}}, "field 'spec' is invalid"),
    ):
        bad = tmp_path / "bad.pt"
        torch.save({**doc, **change}, bad)
        with pytest.raises(InputError, match=msg) as err:
            Predictor.load(bad)
        assert "\n" not in str(err.value)
    # one weight changed after saving (a flipped bit on disk) is caught, not used
    flipped = {k: v.clone() for k, v in doc["state_dict"].items()}
    first = sorted(flipped)[0]
    flipped[first].view(-1)[0] += 1.0
    bad = tmp_path / "flipped.pt"
    torch.save({**doc, "state_dict": flipped}, bad)
    with pytest.raises(InputError, match="checksum mismatch"):
        Predictor.load(bad)
    bad = tmp_path / "missing.pt"
    torch.save({k: v for k, v in doc.items() if k != "state_dict"}, bad)
    with pytest.raises(InputError, match="missing field 'state_dict'"):
        Predictor.load(bad)


def test_spec_validation():
    for kw in (
        {"cells": 34},
        {"method": "nearest"},
        {"frame": "camera"},
        {"prior": "oracle"},
        {"model": "forest"},
        {"width": 0},
    ):
        with pytest.raises(InputError):
            FeatureSpec(**kw).validate()
