"""The heat-map predictor: its targets, its answer rule, its inputs and its untrained start."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pinsa.dough.heightfield import Dough, DoughParams
from pinsa.learning.dataset import load_dataset
from pinsa.learning.features import FeatureSpec, features, frame_rotation
from pinsa.learning.heatmap import (
    add_candidates,
    cell_centres,
    geometric_median,
    heatmap_inputs,
    n_base_channels,
    n_channels,
    soft_target,
)
from pinsa.learning.predictor import Predictor, build_network
from pinsa.perception.measure import measure

SPEC = FeatureSpec()


def test_soft_target_spreads_a_point_over_its_four_cells():
    c = cell_centres(SPEC)
    on_cell = soft_target(SPEC, [c[600]])[0]
    assert on_cell[600] == pytest.approx(1.0) and on_cell.sum() == pytest.approx(1.0)
    # halfway between cells (0, 0), (0, 1), (1, 0), (1, 1) of the centre: a quarter each
    mid = soft_target(SPEC, [[0.005, 0.005]])[0]
    n, k = SPEC.cells, SPEC.cells // 2
    for idx in (k * n + k, k * n + k + 1, (k + 1) * n + k, (k + 1) * n + k + 1):
        assert mid[idx] == pytest.approx(0.25)
    # the weights' centre of mass is the point itself (bilinear)
    t = np.array([[0.0123, -0.0371]])
    w = soft_target(SPEC, t)[0]
    np.testing.assert_allclose(w @ c, t[0], atol=1e-9)


def test_geometric_median_known_answers():
    c = cell_centres(SPEC)
    n = SPEC.cells
    # two places: the answer is the likelier one, not their mean (what MSE would give)
    p = np.zeros(n * n)
    a, b = 5 * n + 5, 25 * n + 30
    p[a], p[b] = 0.6, 0.4
    np.testing.assert_allclose(geometric_median(SPEC, p[None])[0], c[a], atol=1e-4)
    # four equal cells around a corner: the corner between them
    k = n // 2
    q = np.zeros(n * n)
    q[[k * n + k, k * n + k + 1, (k + 1) * n + k, (k + 1) * n + k + 1]] = 0.25
    np.testing.assert_allclose(geometric_median(SPEC, q[None])[0], [0.005, 0.005], atol=5e-4)


def _a_state_and_press():
    dough = Dough.random(DoughParams(), np.random.default_rng(3))
    i, j = np.nonzero(dough.h_m > 0.0005)
    pts = np.column_stack([dough.x_m[j], dough.y_m[i], dough.h_m[i, j]])
    from pinsa.types import DoughCloud, Plane

    state = measure(DoughCloud(pts, Plane((0.0, 0.0, 1.0), 0.0), len(pts)))
    return state, state.highest_xy_m


def test_inputs_hold_the_scan_the_press_offset_and_the_twins_forecast():
    state, press = _a_state_and_press()
    yaw = state.yaw_rad
    x = features(SPEC, state.cloud.points_m, state.centroid_xy_m, yaw, press)
    n = SPEC.cells
    H = x[:-2].reshape(n, n).astype(np.float64) * SPEC.height_scale_m
    rel = x[-2:].astype(np.float64) * SPEC.xy_scale_m
    inp, peak = heatmap_inputs(
        SPEC, H, rel, state.cloud.points_m, state.centroid_xy_m, yaw, press, DoughParams()
    )
    assert inp.shape == (n_base_channels(True), n, n) == (7, n, n)
    np.testing.assert_allclose(inp[0], H / SPEC.height_scale_m, rtol=1e-6)
    # the offset channels vanish at the press point's cell (up to its place in the cell)
    r, c = (np.floor(rel / SPEC.cell_m + 0.5).astype(int) + n // 2)[::-1]
    assert abs(inp[2, r, c]) < 0.06 and abs(inp[3, r, c]) < 0.06
    # the twin's press lowers the dough under the hand: after < before there
    assert inp[6, r, c] < 0 and inp[5].max() > 0
    assert peak is not None and np.hypot(peak[0] - press[0], peak[1] - press[1]) > 0.01
    assert set(np.unique(inp[1])) <= {0.0, 1.0} and inp[1][inp[0] > 0].all()
    bare, no_peak = heatmap_inputs(FeatureSpec(twin=False), H, rel)
    assert bare.shape == (4, n, n) and no_peak is None
    # the candidates' blobs peak on their cells; a missing candidate is an empty channel
    c = np.asarray(state.centroid_xy_m)
    R = frame_rotation(SPEC, yaw)
    excl = c + R @ np.array([0.03, -0.02])
    full = add_candidates(SPEC, inp, c, yaw, excl, None)
    assert full.shape == (n_channels(True), n, n) == (9, n, n)
    r, q = np.unravel_index(np.argmax(full[7]), (n, n))
    assert (r - n // 2, q - n // 2) == (-2, 3) and full[7].max() == pytest.approx(1.0)
    assert not full[8].any()


def test_untrained_network_points_at_the_forecast_peak():
    """With the convolutions silenced the logits are the prior: the twin's highest cell."""
    state, press = _a_state_and_press()
    torch.manual_seed(0)
    net = build_network(SPEC)
    for m in net.body:
        if isinstance(m, torch.nn.Conv2d):
            torch.nn.init.zeros_(m.weight)
            torch.nn.init.zeros_(m.bias)
    predictor = Predictor(net, SPEC, twin_params=DoughParams())
    got = predictor.predict_next_highest(state, press)
    _, peak = heatmap_inputs(
        SPEC,
        *_matrix_and_press(state, press),
        state.cloud.points_m,
        state.centroid_xy_m,
        state.yaw_rad,
        press,
        DoughParams(),
    )
    assert peak is not None
    # within a cell of the forecast's own (2 mm grid) highest point
    assert np.hypot(got[0] - peak[0], got[1] - peak[1]) < 0.012


def _matrix_and_press(state, press):
    x = features(SPEC, state.cloud.points_m, state.centroid_xy_m, state.yaw_rad, press)
    n = SPEC.cells
    return (
        x[:-2].reshape(n, n).astype(np.float64) * SPEC.height_scale_m,
        x[-2:].astype(np.float64) * SPEC.xy_scale_m,
    )


def test_trained_heatmap_round_trips_and_predicts_on_dough(tmp_path, model_dataset):
    from pinsa.learning.train import TrainJob, run_train

    res = run_train(TrainJob(model_dataset, tmp_path / "h.pt", epochs=3, compare_plain=False))
    p = Predictor.load(res.model_path)
    assert p.spec.model == "heatmap" and p.twin_params == DoughParams()
    state = measure(load_dataset(model_dataset).cloud(0))
    xy = p.predict_next_highest(state, state.highest_xy_m)
    # on the dough's footprint, not off it
    d = np.hypot(*(state.cloud.points_m[:, :2] - np.asarray(xy)).T)
    assert d.min() < 0.01
    assert res.report["baselines"]["twin_highest_m"] is not None
