"""Beyond the paper: the next highest point as a heat map over the dough, read on a twin's forecast.

The paper's network regresses the xy of an argmax. That target jumps: after a press the highest
point is one of a few ridges of almost equal height, and which one the noisy camera reports
varies from scan to scan (two frames of one dough put it 2.6 cm apart on average;
``bench_learning``).
A regression trained with MSE answers the mean of those places, which is often on none of them.
Here the network instead gives a probability for each 1 cm cell of the 35 x 35 matrix, and the
answer is the point with the least expected distance to the highest point (the geometric median
of that distribution), which is what the reported mean Euclidean error rewards.

Inputs, per cell of the 35 x 35 matrix (centred on the centroid, in the hand's frame):

- the paper's height matrix (mean height per cell) and where there is dough;
- the cell's offset from the press point (so one small convolution learns the hand's shape);
- with ``twin=True`` (the default): the highest height per cell of a dough model built from the
  scan (``Dough.from_cloud``) before and after the press is simulated on it, and their
  difference. The model forecasts where the press pushes dough up; the network learns how far to
  trust it and how the camera will see the result;
- two candidate answers as Gaussian blobs (sigma one cell): the highest point of the scan outside
  the pressed disc (the second baseline of ``pinsa train``) and the twin's highest point. Their
  exact places are sharper than any 1 cm cell: on noise-free clouds the first alone is 1.0 cm
  off, a heat map without the blobs 1.6 cm.

A few dilated 3 x 3 convolutions (receptive field 31 cells) give one logit per cell, plus learned
multiples of the forecast height (or, without twin, the scan height) and of the first blob, so the
untrained network already points at the forecast's highest cell. Cells with no dough get no
probability.
Trained with cross-entropy on the measured highest point after the press, spread bilinearly over
its 4 nearest cells.

Assumption, stated: in simulation the twin's dough physics is the simulator's (seen only through
the camera); on hardware it must be fitted to press data, as for the twin planners.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.dough import Dough, DoughParams, HandParams
from pinsa.errors import InputError
from pinsa.learning.features import FeatureSpec, frame_rotation

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

#: Channels from the scan: height matrix, dough mask, x and y offset from the press.
SCAN_CHANNELS = 4
#: Channels from the twin: highest height per cell before and after the press, the change.
TWIN_CHANNELS = 3
#: Blob around a candidate answer: Gaussian of this many cells sigma.
BLOB_SIGMA_CELLS = 1.0
#: Offsets from the press are given in units of this many cells.
OFFSET_SCALE_CELLS = 10.0
#: Weiszfeld steps refining the geometric median between cell centres.
WEISZFELD_STEPS = 10


def n_base_channels(twin: bool) -> int:
    """Channels from the scan and the twin (``heatmap_inputs``), before the candidate blobs."""
    return SCAN_CHANNELS + (TWIN_CHANNELS if twin else 0)


def n_channels(twin: bool) -> int:
    """Input channels of the heat-map network: base channels + one blob per candidate."""
    return n_base_channels(twin) + (2 if twin else 1)


def candidate_blobs(spec: FeatureSpec, points_rel_m: Sequence[ArrayLike | None]) -> F32:
    """(k, cells, cells) Gaussian blobs around feature-frame points (zeros for a missing one)."""
    n = spec.cells
    idx = np.arange(n) - n // 2
    out = np.zeros((len(points_rel_m), n, n), dtype=np.float32)
    for k, p in enumerate(points_rel_m):
        if p is None or not np.all(np.isfinite(np.asarray(p, dtype=np.float64))):
            continue
        c = np.asarray(p, dtype=np.float64) / spec.cell_m
        d2 = (idx[None, :] - c[0]) ** 2 + (idx[:, None] - c[1]) ** 2
        out[k] = np.exp(-d2 / (2.0 * BLOB_SIGMA_CELLS**2))
    return out


def prior_channel(twin: bool) -> int:
    """The channel whose height the logits start from: the forecast, else the scan."""
    return SCAN_CHANNELS + 1 if twin else 0


def cell_centres(spec: FeatureSpec) -> F64:
    """(cells^2, 2) feature-frame xy (metres from the centroid) of the cells, row-major."""
    c = (np.arange(spec.cells) - spec.cells // 2) * spec.cell_m
    gx, gy = np.meshgrid(c, c)
    return np.column_stack([gx.ravel(), gy.ravel()])


def max_map(spec: FeatureSpec, h_m: F64, x_m: F64, y_m: F64, centroid: F64, R: F64) -> F64:
    """Highest height per cell of a gridded dough field, on the feature matrix (rows = y)."""
    n = spec.cells
    i, j = np.nonzero(h_m > 0.0)
    q = (np.column_stack([x_m[j], y_m[i]]) - centroid) @ R
    col = np.floor(q[:, 0] / spec.cell_m + n / 2).astype(np.intp)
    row = np.floor(q[:, 1] / spec.cell_m + n / 2).astype(np.intp)
    ok = (col >= 0) & (col < n) & (row >= 0) & (row < n)
    out = np.zeros(n * n)
    np.maximum.at(out, row[ok] * n + col[ok], h_m[i, j][ok])
    return out.reshape(n, n)


def heatmap_inputs(
    spec: FeatureSpec,
    height_matrix_m: ArrayLike,
    press_rel_m: ArrayLike,
    points_m: ArrayLike | None = None,
    centroid_xy_m: ArrayLike | None = None,
    yaw_rad: float = 0.0,
    press_xy_m: ArrayLike | None = None,
    twin_params: DoughParams | None = None,
    twin_hand: HandParams | None = None,
) -> tuple[F32, tuple[float, float] | None]:
    """The network's (channels, cells, cells) input for one press.

    Args:
        spec: the feature layout (``spec.twin`` decides the twin channels).
        height_matrix_m: the paper's (cells, cells) height matrix in the feature frame.
        press_rel_m: the press point in the feature frame (metres from the centroid).
        points_m: the scan's board-frame dough points (for the twin).
        centroid_xy_m: the matrix's centre, board frame (for the twin).
        yaw_rad: the press yaw (the twin's press; and the frame when ``spec.frame == "hand"``).
        press_xy_m: the board-frame press point (for the twin).
        twin_params: the twin's dough model parameters.
        twin_hand: the twin's hand.

    Returns:
        The base channels (``candidate_blobs`` adds the rest), and the twin's highest point
        after the press, board frame (None without twin, or when the twin cannot make the
        press).
    """
    H = np.asarray(height_matrix_m, dtype=np.float64) / spec.height_scale_m
    n = spec.cells
    offs = (np.arange(n) - n // 2) * spec.cell_m
    p = np.asarray(press_rel_m, dtype=np.float64) / spec.cell_m / OFFSET_SCALE_CELLS
    dx = np.broadcast_to(offs[None, :] / spec.cell_m / OFFSET_SCALE_CELLS - p[0], (n, n))
    dy = np.broadcast_to(offs[:, None] / spec.cell_m / OFFSET_SCALE_CELLS - p[1], (n, n))
    out = np.zeros((n_base_channels(spec.twin), n, n), dtype=np.float32)
    out[0], out[2], out[3] = H, dx, dy
    mask = H > 0
    twin_peak: tuple[float, float] | None = None
    if spec.twin:
        if points_m is None or centroid_xy_m is None or press_xy_m is None:
            raise ValueError("heatmap_inputs: the twin channels need the points and the press")
        c = np.asarray(centroid_xy_m, dtype=np.float64)
        R = frame_rotation(spec, yaw_rad)
        dough = Dough.from_cloud(points_m, twin_params, twin_hand)
        before = max_map(spec, dough.h_m, dough.x_m, dough.y_m, c, R) / spec.height_scale_m
        try:
            xy = np.asarray(press_xy_m, dtype=np.float64).reshape(2)
            dough.press((float(xy[0]), float(xy[1])), yaw_rad)
            twin_peak = dough.highest_xy_m()
        except InputError:
            pass  # a press the model's grid cannot hold: the forecast is "no change"
        after = max_map(spec, dough.h_m, dough.x_m, dough.y_m, c, R) / spec.height_scale_m
        out[4], out[5], out[6] = before, after, after - before
        mask |= after > 0
    out[1] = mask
    return out, twin_peak


def add_candidates(
    spec: FeatureSpec,
    base: F32,
    centroid_xy_m: ArrayLike,
    yaw_rad: float,
    excluding_xy_m: ArrayLike,
    twin_peak_xy_m: ArrayLike | None,
) -> F32:
    """The whole input: ``heatmap_inputs``'s base channels and the candidates' blobs.

    Args:
        spec: the feature layout.
        base: ``heatmap_inputs``'s channels.
        centroid_xy_m: the matrix's centre, board frame.
        yaw_rad: the press yaw.
        excluding_xy_m: board-frame highest point outside the pressed disc.
        twin_peak_xy_m: board-frame highest point of the twin after the press (or None).
    """
    R = frame_rotation(spec, yaw_rad)
    c = np.asarray(centroid_xy_m, dtype=np.float64)

    def rel(xy: ArrayLike | None) -> F64 | None:
        return None if xy is None else np.asarray(R.T @ (np.asarray(xy, dtype=np.float64) - c))

    points = [rel(excluding_xy_m)] + ([rel(twin_peak_xy_m)] if spec.twin else [])
    return np.concatenate([base, candidate_blobs(spec, points)]).astype(np.float32)


def soft_target(spec: FeatureSpec, target_rel_m: ArrayLike) -> F32:
    """(n, cells^2) targets: each point spread bilinearly over its 4 nearest cell centres."""
    t = np.asarray(target_rel_m, dtype=np.float64).reshape(-1, 2)
    n = spec.cells
    u = np.clip(t / spec.cell_m + n // 2, 0.0, n - 1 - 1e-9)
    j0 = np.floor(u[:, 0]).astype(np.intp)
    i0 = np.floor(u[:, 1]).astype(np.intp)
    fx, fy = u[:, 0] - j0, u[:, 1] - i0
    out = np.zeros((len(t), n * n), dtype=np.float32)
    rows = np.arange(len(t))
    for di, wy in ((0, 1 - fy), (1, fy)):
        for dj, wx in ((0, 1 - fx), (1, fx)):
            np.add.at(out, (rows, (i0 + di) * n + j0 + dj), wy * wx)
    return out


def geometric_median(spec: FeatureSpec, probs: ArrayLike) -> F64:
    """(n, 2) feature-frame points with the least expected distance under each distribution.

    The best cell centre (exact, over all cells), then Weiszfeld steps between centres.

    Example:
        >>> from pinsa.learning.features import FeatureSpec
        >>> spec = FeatureSpec(cells=5, cell_m=0.01)
        >>> p = np.zeros(25); p[[12, 13]] = [0.7, 0.3]  # centre cell and its +x neighbour
        >>> np.round(geometric_median(spec, p[None]), 4).tolist()
        [[0.0, 0.0]]
    """
    P = np.asarray(probs, dtype=np.float64).reshape(-1, spec.cells * spec.cells)
    P = P / P.sum(axis=1, keepdims=True)
    C = cell_centres(spec)
    D = np.hypot(C[:, None, 0] - C[None, :, 0], C[:, None, 1] - C[None, :, 1])
    z = C[np.argmin(P @ D, axis=1)]
    eps = 1e-3 * spec.cell_m
    for _ in range(WEISZFELD_STEPS):
        w = P / (np.hypot(C[None, :, 0] - z[:, None, 0], C[None, :, 1] - z[:, None, 1]) + eps)
        z = (w @ C) / w.sum(axis=1, keepdims=True)
    return np.asarray(z, dtype=np.float64)


def softmax(logits: ArrayLike) -> F64:
    """Row-wise softmax (numerically safe)."""
    a = np.asarray(logits, dtype=np.float64)
    a = a - a.max(axis=1, keepdims=True)
    e = np.exp(a)
    return np.asarray(e / e.sum(axis=1, keepdims=True), dtype=np.float64)


def build_heatmap_network(spec: FeatureSpec) -> Any:
    """The heat-map network for ``spec`` (see the module docstring)."""
    import torch

    class HeatmapNet(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            w = spec.width
            layers: list[torch.nn.Module] = []
            c_in = n_channels(spec.twin)
            for dilation in (1, 2, 4, 8):
                layers += [torch.nn.Conv2d(c_in, w, 3, padding=dilation, dilation=dilation)]
                layers += [torch.nn.ReLU()]
                c_in = w
            layers.append(torch.nn.Conv2d(w, 1, 1))
            self.body = torch.nn.Sequential(*layers)
            # logits start as 50 x the prior height (2.5 per mm at 2 cm per unit) and 0 x the
            # first candidate's blob; the factor 10 lets Adam move the gains as fast as the
            # other weights
            self.prior_gain = torch.nn.Parameter(torch.tensor(5.0))
            self.blob_gain = torch.nn.Parameter(torch.tensor(0.0))
            self.prior = prior_channel(spec.twin)
            self.blob = n_base_channels(spec.twin)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            logits = self.body(x)[:, 0] + 10.0 * self.prior_gain * x[:, self.prior]
            logits = logits + 10.0 * self.blob_gain * x[:, self.blob]
            return logits.masked_fill(x[:, 1] <= 0, -30.0).flatten(1)

    return HeatmapNet()
