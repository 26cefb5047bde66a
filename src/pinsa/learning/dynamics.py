"""A learned dynamics model of the whole height map: a network's correction over the physics.

``LearnedModel`` is a ``DoughModel`` (``pinsa.dough.model``): its twins are ``LearnedDough``
objects, which a twin planner copies and presses like any ``Dough``. One press::

    board map h (2 mm)  --sample-->  before window B   (hand frame, cells_u x cells_v of 4 mm)
    physics press (base model)  -->  base map h'  --sample-->  physics window P
    network([B, P, hand], residual) or network([B, hand]) --> correction C (window)
    h <- h' + C  (or h + C without physics), C turned back onto the board grid, clipped at 0,
    heights below the measurement floor set to 0

The window (``DynamicsSpec``) lies along the press's yaw: rows along the fingers (u), columns
across (v, towards the thumb), centred ``centre_u_m`` behind the fingertip, where the hand
squeezes dough out (56 x 48 cells of 4 mm: u in [-0.15, 0.07] m, v in [-0.1, 0.1] m, where the
measured maps change). Inputs, heights divided by ``height_scale_m`` (2 cm): the before window,
the physics' after window (residual only), the hand's lower surface at the bottom of the press
(clipped at 8 cm: the same for every press in this frame, so it says where the hand is), and
each cell's board x and y (``board_channels``: the camera sees each place from its own side,
which the hand frame alone does not say). The network is a small U-Net (two 3x3 convolutions
and ReLUs at each of three scales, 56x48 -> 28x24 -> 14x12, nearest upsampling and skips,
``width`` = 8 channels: 18k weights); its output is one channel, the correction in the window.

- ``residual=True`` (the default): the correction is added to the physical model's map after the
  press; the network learns what the physics gets wrong, the camera's part included.
- ``residual=False``: the network alone predicts the change of the before window (the physics
  only says whether the hand touches the dough at all), to measure what the physics is worth.

Volume is not kept by default: the model is of the *measured* map. ``keep_volume`` gives the
volume a correction made or took back where it acted (measured below: it does not help); the
physics inside conserves volume. ``floor_m`` can clear heights below the camera's floor (the
segmentation keeps no point below ``above_plane_m``, so measured maps hold no cell under 3 mm);
off by default, as it makes the physics' error worse (1.92 -> 1.98 mm 3 presses ahead on
``varied``): the thin rim the physics spreads is not what the camera misses.

``train_learned`` fits the network on the training doughs' presses: the L1 error over the
footprint cells of the window (where the map before, the measured map after or the prediction
hold dough, as ``pinsa.learning.fit.k_step_error`` counts; with the empty board in the loss an
L1 fit settles on no correction at all), Adam with a cosine decay, batches of 16. First one
press ahead from each measured map, then (``unroll``) also from the model's own 1 .. k-1-press
predictions, re-simulated with the current network every few epochs, each trained towards the
map measured after its next press, since the model is judged k presses ahead with no scan
between. Up to 4 of the training doughs are held out to keep the epoch with the lowest
3-press-ahead error on them (epoch 0, the physics alone, included). It is deterministic for a
seed and a thread count.

Measured (issue 12; held-out k-step MAE in mm for k = 1 .. 5, ``split_doughs(doughs, 0.25, 0)``
of 300 station presses per world; "fitted" is ``fit_physical(train, max_evaluations=150)``;
"learned" is residual over the fitted model, unroll 3, trained on the 238-250 training presses
or on 900 more presses of the same world, other doughs, seed 11)::

    world         default             fitted              learned (300)       learned (900)
    varied        1.51 1.75 1.92 2.10 1.33 1.47 1.56 1.66 1.31 1.43 1.52 1.61 1.27 1.38 1.47 1.56
    default       1.37 1.50 1.52 1.57 1.34 1.46 1.48 1.53 1.30 1.41 1.44 1.49 1.27 1.34 1.35 1.40
    creep         1.39 1.65 1.77 1.93 1.20 1.31 1.35 1.41 1.21 1.34 1.39 1.45 1.15 1.25 1.29 1.33
    sticky-stiff  1.96 2.41 2.73 3.08 1.43 1.59 1.70 1.82 1.43 1.59 1.70 1.82 1.38 1.50 1.59 1.69

(k = 1, 2, 3, 5.) Without physics the network does no better than the fitted physics (varied,
900 presses: 1.38 1.56 1.70 1.86); training on unrolled presses gains a little 3-5 presses
ahead (varied, 900: 1.49 / 1.59 mm at k = 3 / 5 with one-step pairs only, 1.47 / 1.56 with
unroll 3) for 4x the training time; ``keep_volume`` loses 0.01 mm. The learned model's 3-press
error is 0.58 (sticky-stiff) to 0.89 (default) of the default model's, not the half the issue
asked for: on the default world the physics is exact and still errs 1.37 mm a press ahead, the
camera's part (two scans of unchanged dough differ by 0.74 mm per cell; the dough's far side
is hidden from the camera), which no model of the map can take away. Training takes 2-6 min on
one core of a busy 2-core machine for 300 presses (40 epochs; 10 min for 900 presses, 20
epochs); a press 4.4 ms (the physics alone 1.2 ms, the network 1.5 ms).

Example (a tiny, untrained model: the physics exactly)::

    model = LearnedModel.untrained(PhysicalModel())
    twin = model.from_map(Dough.random(DoughParams(), np.random.default_rng(0)).h_m)
    twin.press(twin.highest_xy_m(), 0.3)
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from pinsa.dough.hand import hand_profile
from pinsa.dough.heightfield import Dough, PressEffect
from pinsa.dough.model import DoughModel, PhysicalModel
from pinsa.dough.params import DoughParams
from pinsa.errors import InputError
from pinsa.learning.fit import FOOTPRINT_M, DoughPresses, k_step_error
from pinsa.learning.predictor import weights_checksum

FORMAT_VERSION = 1
MODEL_KIND = "pinsa-learned-dough-model"
#: ``train_learned`` holds out at most this many training doughs (each epoch presses them all)
MAX_VALIDATION_DOUGHS = 4
#: the last layer's initial weights, as a share of torch's default (``train_learned``)
OUTPUT_INIT_SCALE = 0.1
#: board coordinates are divided by this for the network
BOARD_SCALE_M = 0.1
RETRAIN_HINT = "train it again: pinsa fit DATA.h5 --kind learned --out MODEL.pt"

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]


@dataclass(frozen=True)
class DynamicsSpec:
    """The window, the network and the measurement floor of a learned model.

    Attributes:
        cells_u: window rows, along the fingers (u); a multiple of 4.
        cells_v: window columns, across the hand (v); a multiple of 4.
        cell_m: window cell size.
        centre_u_m: the window's centre in u, from the fingertip (negative: behind it).
        centre_v_m: its centre in v.
        height_scale_m: heights are divided by this for the network.
        hand_clip_m: the hand channel's heights are clipped at this.
        width: channels of the network's first scale (twice that below).
        residual: the network corrects the physics (True) or replaces it (False).
        board_channels: the network also reads each window cell's board x and y.
        keep_volume: the correction is made volume-neutral on the board (``apply_correction``).
        floor_m: heights below this are cleared after a press (the camera's floor); 0: none.
    """

    cells_u: int = 56
    cells_v: int = 48
    cell_m: float = 0.004
    centre_u_m: float = -0.04
    centre_v_m: float = 0.0
    height_scale_m: float = 0.02
    hand_clip_m: float = 0.08
    width: int = 8
    residual: bool = True
    board_channels: bool = True
    keep_volume: bool = False
    floor_m: float = 0.0

    @property
    def channels(self) -> int:
        """Network inputs: before, physics after (residual only), hand, board y and x."""
        return 2 + int(self.residual) + 2 * int(self.board_channels)

    def validate(self) -> None:
        """Check the values.

        Raises:
            InputError: a value out of range, naming it.
        """
        if not (8 <= self.cells_u <= 256 and 8 <= self.cells_v <= 256):
            raise InputError("learned model: cells_u and cells_v must be between 8 and 256")
        if self.cells_u % 4 or self.cells_v % 4:
            raise InputError("learned model: cells_u and cells_v must be multiples of 4")
        if not (0.0005 <= self.cell_m <= 0.02):
            raise InputError(f"learned model: cell_m {self.cell_m} must be in [0.0005, 0.02] m")
        if not all(
            math.isfinite(v) for v in (self.centre_u_m, self.centre_v_m, self.floor_m)
        ) or not (0.0 <= self.floor_m < 0.02):
            raise InputError("learned model: centre_u_m, centre_v_m and floor_m must be finite")
        if not (self.height_scale_m > 0.0 and self.hand_clip_m > 0.0):
            raise InputError("learned model: height_scale_m and hand_clip_m must be positive")
        if not (1 <= self.width <= 128):
            raise InputError(f"learned model: width {self.width} must be between 1 and 128")

    def window_uv_m(self) -> tuple[F64, F64]:
        """Hand-frame u of each window row and v of each column (cell centres)."""
        a = np.arange(self.cells_u, dtype=np.float64) - 0.5 * (self.cells_u - 1)
        b = np.arange(self.cells_v, dtype=np.float64) - 0.5 * (self.cells_v - 1)
        return self.centre_u_m + a * self.cell_m, self.centre_v_m + b * self.cell_m


@functools.cache
def _network_class() -> Any:
    """The U-Net's class (torch imported here, once, only when a network is built)."""
    import torch
    from torch import nn

    def block(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
        return nn.Sequential(
            nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1),
            nn.ReLU(),
            nn.Conv2d(c_out, c_out, 3, padding=1),
            nn.ReLU(),
        )

    class WindowUNet(nn.Module):
        """Three scales of two 3x3 convolutions, nearest upsampling and skips; 1 output."""

        def __init__(self, channels: int, width: int) -> None:
            super().__init__()
            w = width
            self.enc1 = block(channels, w)
            self.enc2 = block(w, 2 * w, stride=2)
            self.enc3 = block(2 * w, 2 * w, stride=2)
            self.dec2 = block(4 * w, 2 * w)
            self.dec1 = block(3 * w, w)
            self.out = nn.Conv2d(w, 1, 1)
            # an untrained model adds nothing: the residual model starts as the physics
            for p in self.out.parameters():
                nn.init.zeros_(p)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            e1 = self.enc1(x)
            e2 = self.enc2(e1)
            e3 = self.enc3(e2)
            up = nn.functional.interpolate(e3, scale_factor=2.0, mode="nearest")
            d2 = self.dec2(torch.cat([up, e2], dim=1))
            up = nn.functional.interpolate(d2, scale_factor=2.0, mode="nearest")
            d1 = self.dec1(torch.cat([up, e1], dim=1))
            return self.out(d1)[:, 0]

    return WindowUNet


def build_network(spec: DynamicsSpec) -> Any:
    """A fresh network for ``spec`` (its weights drawn from torch's generator)."""
    return _network_class()(spec.channels, spec.width)


class LearnedModel(DoughModel):
    """A physical model and a network that corrects (or replaces) its presses.

    Attributes:
        base: the physics pressed first (and whose grid and hand the twins have).
        spec: the window, network layout and floor.
        network: the torch network (kept in eval mode).
        info: what training recorded (plain values; stored in the file).
    """

    label = "learned"

    def __init__(
        self,
        base: PhysicalModel,
        spec: DynamicsSpec,
        network: Any,
        info: dict[str, Any] | None = None,
    ) -> None:
        spec.validate()
        self.base = base
        self.spec = spec
        self.network = network.eval()
        self.info: dict[str, Any] = dict(info or {})
        self._u_m, self._v_m = spec.window_uv_m()
        # the hand's surface in the window frame is the same for every press
        surface = hand_profile(base.hand).lookup(self._u_m[:, None], self._v_m[None, :])
        self._hand_m: F64 = np.asarray(surface, dtype=np.float64)
        x0, _, y0, _ = base.dough.grid_extent_m
        self._cell_m = base.dough.cell_m
        self._x0_m, self._y0_m = x0 + 0.5 * self._cell_m, y0 + 0.5 * self._cell_m

    @classmethod
    def untrained(
        cls, base: PhysicalModel, spec: DynamicsSpec | None = None, seed: int = 0
    ) -> LearnedModel:
        """A model whose network adds nothing yet (residual: the physics exactly)."""
        spec = spec if spec is not None else DynamicsSpec()
        spec.validate()
        with _torch_seed(seed):
            network = build_network(spec)
        return cls(base, spec, network)

    @property
    def params(self) -> DoughParams:
        """The base model's dough values (grid and material)."""
        return self.base.dough

    @property
    def residual(self) -> bool:
        """Whether the network corrects the physics (rather than replacing it)."""
        return self.spec.residual

    def from_map(self, h_m: ArrayLike) -> LearnedDough:
        """A ``LearnedDough`` with the heights ``h_m`` on the base model's grid."""
        return LearnedDough(h_m, self)

    # --- the window ---------------------------------------------------------------------

    def window_indices(self, dough: Dough, xy_m: tuple[float, float], yaw_rad: float) -> F64:
        """(2, cells_u, cells_v) fractional (row, column) board indices of the window's cells."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        u, v = self._u_m[:, None], self._v_m[None, :]
        x = xy_m[0] + c * u - s * v
        y = xy_m[1] + s * u + c * v
        cell = dough.cell_m
        return np.stack([(y - dough.y_m[0]) / cell, (x - dough.x_m[0]) / cell])

    @staticmethod
    def sample(h_m: F64, indices: F64) -> F64:
        """Bilinear heights of ``h_m`` at ``indices`` (``window_indices``); 0 off the grid."""
        return np.asarray(ndimage.map_coordinates(h_m, indices, order=1, mode="constant", cval=0.0))

    def inputs(self, before_w: F64, base_w: F64 | None, indices: F64, lift_m: float = 0.0) -> F32:
        """The network's (C, cells_u, cells_v) input for one press, scaled.

        Args:
            before_w: the window of the map before the press.
            base_w: the window of the physics' map after it (residual models).
            indices: the window's board indices (``window_indices``), for the board channels.
            lift_m: how far above the board the hand stops.
        """
        sp = self.spec
        k = 1.0 / sp.height_scale_m
        hand = np.minimum(self._hand_m + lift_m, sp.hand_clip_m) * k
        chans = [before_w * k]
        if sp.residual and base_w is not None:
            chans.append(base_w * k)
        chans.append(hand)
        if sp.board_channels:
            # where the window lies on the board, and which way: the camera sees each place
            # from its own side (occlusion), which the hand frame alone does not say
            chans.append((self._y0_m + indices[0] * self._cell_m) / BOARD_SCALE_M)
            chans.append((self._x0_m + indices[1] * self._cell_m) / BOARD_SCALE_M)
        return np.stack(chans).astype(np.float32)

    def correction(self, inputs: F32) -> F64:
        """The network's correction (metres, window frame) for one press's ``inputs``."""
        import torch

        with torch.inference_mode():
            out = self.network(torch.from_numpy(inputs[None]))[0]
        return np.asarray(out.numpy(), dtype=np.float64) * self.spec.height_scale_m

    def apply_correction(
        self, dough: Dough, corr_m: F64, xy_m: tuple[float, float], yaw_rad: float
    ) -> tuple[int, int, int, int]:
        """Add a window correction to ``dough.h_m`` on the board grid, clip and floor it.

        The board cells whose centres the turned window covers (never the grid's outermost
        ones, which stay empty) get the bilinear correction at their hand-frame position.

        Returns:
            (r0, r1, c0, c1): the board cells changed.
        """
        sp = self.spec
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        hu = 0.5 * sp.cells_u * sp.cell_m
        hv = 0.5 * sp.cells_v * sp.cell_m
        cu = xy_m[0] + c * sp.centre_u_m - s * sp.centre_v_m
        cv = xy_m[1] + s * sp.centre_u_m + c * sp.centre_v_m
        ex = abs(c) * hu + abs(s) * hv  # half extent of the turned window along x and y
        ey = abs(s) * hu + abs(c) * hv
        cell = dough.cell_m
        ny, nx = dough.h_m.shape
        x0, y0 = dough.x_m[0], dough.y_m[0]
        c0 = max(math.floor((cu - ex - x0) / cell), 1)
        c1 = min(math.ceil((cu + ex - x0) / cell) + 1, nx - 1)
        r0 = max(math.floor((cv - ey - y0) / cell), 1)
        r1 = min(math.ceil((cv + ey - y0) / cell) + 1, ny - 1)
        if r0 >= r1 or c0 >= c1:
            return (0, 0, 0, 0)
        dx = dough.x_m[None, c0:c1] - xy_m[0]
        dy = dough.y_m[r0:r1, None] - xy_m[1]
        a = (c * dx + s * dy - self._u_m[0]) / sp.cell_m
        b = (-s * dx + c * dy - self._v_m[0]) / sp.cell_m
        add = ndimage.map_coordinates(
            corr_m, np.stack(np.broadcast_arrays(a, b)), order=1, mode="constant", cval=0.0
        )
        box = dough.h_m[r0:r1, c0:c1]
        new = np.maximum(box + add, 0.0)
        if sp.keep_volume:
            # the volume the correction made or took is given back where it acted, in
            # proportion to how much it changed each cell (to within the clip at 0)
            acted = np.abs(new - box)
            dv = float(new.sum() - box.sum())
            total = float(acted.sum())
            if dv != 0.0 and total > 0.0:
                new -= dv / total * acted
                np.maximum(new, 0.0, out=new)
        box[...] = new
        if sp.floor_m > 0.0:
            box[box < sp.floor_m] = 0.0
        return (r0, r1, c0, c1)

    # --- the file -----------------------------------------------------------------------

    def to_bytes(self, info: dict[str, Any] | None = None) -> bytes:
        """The model file's content (what ``save`` writes)."""
        import io

        import torch

        from pinsa.learning.model_file import physical_model_toml

        state = self.network.state_dict()
        doc = {
            "format_version": FORMAT_VERSION,
            "kind": MODEL_KIND,
            "spec": dataclasses.asdict(self.spec),
            "base_model_toml": physical_model_toml(self.base, {"label": self.base.label}),
            "state_dict": state,
            "weights_sha256": weights_checksum(state),
            "info": _plain_values(info if info is not None else self.info),
        }
        buf = io.BytesIO()
        torch.save(doc, buf)
        return buf.getvalue()

    def save(self, path: str | Path, info: dict[str, Any] | None = None) -> None:
        """Write the model file atomically.

        Raises:
            InputError: the folder cannot be written.
        """
        from pinsa.atomic import write_bytes_atomic

        write_bytes_atomic(path, self.to_bytes(info))

    @classmethod
    def load(cls, path: str | Path) -> LearnedModel:
        """Read a model file written by ``save``.

        Raises:
            InputError: a missing, unreadable, truncated or foreign file, a newer format, or
                weights that do not match their checksum or the stored layout (one line,
                naming the file).
        """
        import torch

        from pinsa.learning.model_file import parse_physical_model

        p = Path(path)
        if not p.is_file():
            raise InputError(f"{p}: learned dough model not found; {RETRAIN_HINT}")
        try:
            # weights_only: a model file holds tensors and plain values, never code to run
            doc = torch.load(p, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many types for a bad file
            raise InputError(
                f"{p}: not a readable learned dough model ({type(exc).__name__}: damaged or "
                f"truncated?); {RETRAIN_HINT}"
            ) from None
        if not isinstance(doc, dict) or doc.get("kind") != MODEL_KIND:
            raise InputError(
                f"{p}: not a learned dough model (a .toml is a physical one); {RETRAIN_HINT}"
            )
        version = doc.get("format_version")
        if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
            raise InputError(
                f"{p}: learned model format_version {version!r}; this pinsa reads up to "
                f"{FORMAT_VERSION} (upgrade pinsa or retrain)"
            )
        for key in ("spec", "base_model_toml", "state_dict", "weights_sha256"):
            if key not in doc:
                raise InputError(f"{p}: learned model is missing {key!r}; {RETRAIN_HINT}")
        try:
            spec = DynamicsSpec(**doc["spec"])
            spec.validate()
        except (TypeError, InputError) as exc:
            raise InputError(
                f"{p}: learned model's spec is invalid ({exc}); {RETRAIN_HINT}"
            ) from None
        if not isinstance(doc["base_model_toml"], str):
            raise InputError(f"{p}: learned model's base model is not text; {RETRAIN_HINT}")
        base = parse_physical_model(doc["base_model_toml"], f"{p} (base model)")
        try:
            intact = weights_checksum(doc["state_dict"]) == doc["weights_sha256"]
        except (AttributeError, TypeError, RuntimeError):
            intact = False
        if not intact:
            raise InputError(f"{p}: learned model weights are corrupt (checksum); {RETRAIN_HINT}")
        network = build_network(spec)
        try:
            network.load_state_dict(doc["state_dict"])
        except (RuntimeError, KeyError, TypeError, AttributeError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(
                f"{p}: learned model weights do not fit ({first}); {RETRAIN_HINT}"
            ) from None
        info = doc.get("info")
        return cls(base, spec, network, info if isinstance(info, dict) else {})


class LearnedDough(Dough):
    """A twin whose presses are the base physics plus the network's correction.

    Attributes:
        model: the learned model (shared by copies: a copy is independent in its heights).
    """

    def __init__(self, h_m: ArrayLike, model: LearnedModel) -> None:
        super().__init__(h_m, model.base.dough, model.base.hand)
        self.model = model

    def copy(self) -> LearnedDough:
        """An independent copy of the heights, with the same model."""
        return LearnedDough(self.h_m, self.model)

    def press(
        self,
        xy_m: tuple[float, float] | ArrayLike,
        yaw_rad: float,
        lift_m: float = 0.0,
        reference: bool = False,
    ) -> PressEffect:
        """Press as the base physics does, then add the network's correction.

        Without physics (``residual=False``) the physics is pressed on a scratch copy, only to
        learn whether (and where) the hand touches; the new heights are the network's alone.
        The returned window covers every cell either changed. ``reference`` as
        ``Dough.press`` (the physics' path; the network is the same either way).

        Raises:
            InputError: as ``Dough.press`` (a non-finite press, or dough pushed onto the grid's
                edge); the dough is left unchanged.
        """
        x, y = (float(v) for v in np.asarray(xy_m, dtype=float).reshape(2))
        yaw = float(yaw_rad)
        m = self.model
        idx = m.window_indices(self, (x, y), yaw)
        before_w = m.sample(self.h_m, idx)
        if m.spec.residual:
            effect = super().press((x, y), yaw, lift_m, reference)
            if effect.contact_area_m2 == 0.0:
                return effect
            inp = m.inputs(before_w, m.sample(self.h_m, idx), idx, lift_m)
        else:
            scratch = Dough(self.h_m, self.params, self.hand)
            effect = scratch.press((x, y), yaw, lift_m, reference)
            if effect.contact_area_m2 == 0.0:
                return effect
            inp = m.inputs(before_w, None, idx, lift_m)
        box = m.apply_correction(self, m.correction(inp), (x, y), yaw)
        return dataclasses.replace(effect, window=_union(effect.window, box))


def _plain_values(info: dict[str, Any]) -> dict[str, Any]:
    """``info`` as JSON values (numpy values as numbers and lists): what ``weights_only`` reads."""

    def plain(o: Any) -> Any:
        return o.tolist() if hasattr(o, "tolist") else str(o)

    out: dict[str, Any] = json.loads(json.dumps(info, default=plain))
    return out


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """The smallest (r0, r1, c0, c1) box holding both (an empty box is (0, 0, 0, 0))."""
    if a[0] >= a[1] or a[2] >= a[3]:
        return b
    if b[0] >= b[1] or b[2] >= b[3]:
        return a
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))


@contextlib.contextmanager
def _torch_seed(seed: int) -> Iterator[None]:
    """Seed torch's generator for the block, leaving the caller's generator as it was."""
    import torch

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


@contextlib.contextmanager
def _torch_threads(threads: int) -> Iterator[None]:
    """Run the block with ``threads`` torch CPU threads, then restore the caller's count."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def measured_floor_m(doughs: Sequence[DoughPresses]) -> float:
    """The lowest height the maps hold (their 0.1th percentile of dough cells), 0 if under 0.5 mm.

    A segmented scan holds no dough below the segmentation's ``above_plane_m`` (those points
    are taken for board), so neither should a model of the measured map.
    """
    heights = [d.maps_m[d.maps_m > 0.0] for d in doughs]
    pooled = np.concatenate(heights) if heights else np.zeros(0, dtype=np.float32)
    if pooled.size == 0:
        return 0.0
    floor = float(np.percentile(pooled, 0.1))
    return floor if floor >= FOOTPRINT_M else 0.0


@dataclass(frozen=True, eq=False)
class _Samples:
    """Training pairs, scaled.

    Attributes:
        x: (n, C, U, V) network inputs.
        offset: (n, U, V) the window the correction is added to (the physics' after window, or
            the before window without physics).
        before: (n, U, V) the before window.
        target: (n, U, V) the measured after window.
    """

    x: F32
    offset: F32
    before: F32
    target: F32

    def __len__(self) -> int:
        return len(self.target)

    @staticmethod
    def of(rows: list[tuple[F32, F32, F32, F32]], spec: DynamicsSpec) -> _Samples:
        if not rows:
            w = np.zeros((0, spec.cells_u, spec.cells_v), np.float32)
            return _Samples(np.zeros((0, spec.channels, *w.shape[1:]), np.float32), w, w, w)
        return _Samples(*(np.stack([r[k] for r in rows]) for k in range(4)))

    @staticmethod
    def concat(a: _Samples, b: _Samples) -> _Samples:
        return _Samples(*(np.concatenate([getattr(a, f), getattr(b, f)]) for f in _SAMPLE_FIELDS))


_SAMPLE_FIELDS = ("x", "offset", "before", "target")


def _sample(
    model: LearnedModel, h_m: F64, xy_m: tuple[float, float], yaw_rad: float, after_m: F64
) -> tuple[F32, F32, F32, F32] | None:
    """One training pair (see ``_Samples``) for pressing ``h_m``, towards the measured map.

    None where the physics refuses the press or the hand misses (the model does not use the
    network there).
    """
    base = model.base.from_map(h_m)
    idx = model.window_indices(base, xy_m, yaw_rad)
    before_w = model.sample(h_m, idx)
    try:
        effect = base.press(xy_m, yaw_rad)
    except InputError:
        return None
    if effect.contact_area_m2 == 0.0:
        return None
    k = 1.0 / model.spec.height_scale_m
    after_w = model.sample(after_m, idx)
    if model.spec.residual:
        base_w = model.sample(base.h_m, idx)
        x, offset = model.inputs(before_w, base_w, idx), base_w
    else:
        x, offset = model.inputs(before_w, None, idx), before_w
    return (
        x,
        (offset * k).astype(np.float32),
        (before_w * k).astype(np.float32),
        (after_w * k).astype(np.float32),
    )


def _press_of(d: DoughPresses, s: int) -> tuple[tuple[float, float], float]:
    return (float(d.press_xy_m[s, 0]), float(d.press_xy_m[s, 1])), float(d.yaw_rad[s])


def _one_step_samples(model: LearnedModel, doughs: Sequence[DoughPresses]) -> _Samples:
    """A pair for every press, from the map measured before it."""
    rows = []
    for d in doughs:
        for s in range(d.n_presses):
            xy, yaw = _press_of(d, s)
            before = d.maps_m[d.before[s]].astype(np.float64)
            r = _sample(model, before, xy, yaw, d.maps_m[d.after[s]].astype(np.float64))
            if r is not None:
                rows.append(r)
    return _Samples.of(rows, model.spec)


def _unrolled_samples(model: LearnedModel, doughs: Sequence[DoughPresses], unroll: int) -> _Samples:
    """A pair for each press j = 1 .. unroll - 1 into every chain, from the model's own map.

    The model (with its network as it is now) presses the map measured before the chain's
    first press j times; the pair is that map, the chain's next press, and the map measured
    after it.
    """
    rows = []
    for d in doughs:
        for s in d.chain_starts(unroll):
            twin = model.from_map(d.maps_m[d.before[s]].astype(np.float64))
            for j in range(1, unroll):
                try:
                    twin.press(*_press_of(d, s + j - 1))
                except InputError:
                    break
                xy, yaw = _press_of(d, s + j)
                after = d.maps_m[d.after[s + j]].astype(np.float64)
                r = _sample(model, twin.h_m, xy, yaw, after)
                if r is not None:
                    rows.append(r)
    return _Samples.of(rows, model.spec)


def _validation_split(
    doughs: Sequence[DoughPresses], fraction: float, seed: int
) -> tuple[list[DoughPresses], list[DoughPresses]]:
    """(fit, validation) doughs; no validation below 3 doughs or at ``fraction`` 0."""
    if fraction <= 0.0 or len(doughs) < 3:
        return list(doughs), []
    n_val = min(max(1, round(fraction * len(doughs))), len(doughs) - 2, MAX_VALIDATION_DOUGHS)
    order = np.random.default_rng([seed, 1]).permutation(len(doughs))
    val = set(order[:n_val].tolist())
    return (
        [d for k, d in enumerate(doughs) if k not in val],
        [d for k, d in enumerate(doughs) if k in val],
    )


def _validation_error_m(model: LearnedModel, doughs: Sequence[DoughPresses], k: int) -> float:
    """The k-step MAE on ``doughs`` (the judged quantity; a shorter chain if none is ``k`` long)."""
    for kk in range(k, 0, -1):
        try:
            return k_step_error(model, doughs, kk).mae_m
        except InputError:
            continue
    return math.inf


def train_learned(
    train: Sequence[DoughPresses],
    base: PhysicalModel,
    *,
    residual: bool = True,
    seed: int = 0,
    epochs: int = 40,
    threads: int = 1,
    progress: Callable[[int, int, float], None] | None = None,
    unroll: int = 3,
    floor: bool = False,
    spec: DynamicsSpec | None = None,
    val_fraction: float = 0.2,
    val_k: int = 3,
    learning_rate: float = 1e-3,
    batch_size: int = 16,
    refresh_every: int = 5,
) -> LearnedModel:
    """Train a learned model on the training doughs' presses (module docstring).

    Args:
        train: training doughs (``pinsa.learning.fit.press_maps``); a share of them is held out
            to choose the epoch; the caller's held-out doughs are never seen.
        base: the physical model pressed first (residual) or asked only whether the hand
            touches (``residual=False``).
        residual: the network corrects the physics (True) or replaces it.
        seed: seeds the network's weights, the validation split and the batch order.
        epochs: passes over the training pairs.
        threads: torch CPU threads while training (the caller's count is restored).
        progress: called after each epoch with (epoch, epochs, validation error in m).
        unroll: also train on pairs from the model's own 1 .. unroll - 1 press predictions
            (1: one-step pairs only).
        floor: clear heights below the training maps' lowest (the camera's floor).
        spec: the window and network (default ``DynamicsSpec()``; its ``residual`` and
            ``floor_m`` are set here).
        val_fraction: share of the training doughs held out to choose the epoch (0: none;
            none either below 3 doughs, when the last epoch is kept); at most 4 doughs.
        val_k: the epoch kept has the lowest ``val_k``-press-ahead error on them.
        learning_rate: Adam's step size (decayed to a tenth by a cosine over the epochs).
        batch_size: pairs per Adam step.
        refresh_every: epochs between re-simulations of the unrolled pairs.

    Returns:
        The model at the epoch with the lowest validation error (``info`` says which).

    Raises:
        InputError: no training press the physics can press, or a setting out of range.
    """
    import torch

    if epochs < 0 or batch_size < 1 or unroll < 1 or refresh_every < 1 or threads < 1:
        raise InputError(
            "train_learned: epochs must be >= 0; batch_size, unroll, refresh_every and threads >= 1"
        )
    if not (learning_rate > 0.0) or not (0.0 <= val_fraction < 1.0):
        raise InputError("train_learned: learning_rate must be > 0, val_fraction in [0, 1)")
    t0 = time.perf_counter()
    floor_m = measured_floor_m(train) if floor else 0.0
    spec = dataclasses.replace(spec or DynamicsSpec(), residual=residual, floor_m=floor_m)
    spec.validate()
    fit_doughs, val_doughs = _validation_split(train, val_fraction, seed)
    rng = np.random.default_rng([seed, 2])
    with _torch_threads(threads):
        with _torch_seed(seed):
            network = build_network(spec)
            physics_state = _state_copy(network)  # the last layer zero: the base model's twin
            # a zero last layer passes no gradient on, and an L1 loss then sits on a plateau
            # for a hundred steps: start it small instead
            network.out.reset_parameters()
            for p in network.out.parameters():
                p.data.mul_(OUTPUT_INIT_SCALE)
        model = LearnedModel(base, spec, network)
        one = _one_step_samples(model, fit_doughs)
        if len(one) == 0:
            raise InputError("train_learned: no training press the physics can press")
        extra = _Samples.of([], spec)
        opt = torch.optim.Adam(network.parameters(), lr=learning_rate)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(
            opt, T_max=max(epochs, 1), eta_min=0.1 * learning_rate
        )
        best_epoch, best_state = 0, physics_state
        best_err = math.inf
        if val_doughs:
            start = LearnedModel(base, spec, build_network(spec).eval())
            start.network.load_state_dict(physics_state)
            best_err = _validation_error_m(start, val_doughs, val_k)
        curve = [best_err]
        warmup = max(epochs // 4, 1)
        for epoch in range(1, epochs + 1):
            if unroll > 1 and epoch > warmup and (epoch - warmup - 1) % refresh_every == 0:
                extra = _unrolled_samples(model, fit_doughs, unroll)
            data = _Samples.concat(one, extra)
            network.train()
            for b in np.array_split(rng.permutation(len(data)), max(len(data) // batch_size, 1)):
                loss = _footprint_l1(network, data, b, FOOTPRINT_M / spec.height_scale_m)
                opt.zero_grad()
                loss.backward()
                opt.step()
            sched.step()
            network.eval()
            err = _validation_error_m(model, val_doughs, val_k) if val_doughs else math.inf
            curve.append(err)
            if not val_doughs or err < best_err:
                best_err, best_epoch, best_state = err, epoch, _state_copy(network)
            if progress is not None:
                progress(epoch, epochs, err)
        network.load_state_dict(best_state)
        network.eval()
    model.info = {
        "residual": residual,
        "seed": seed,
        "epochs": epochs,
        "best_epoch": best_epoch,
        "unroll": unroll,
        "val_k": val_k,
        "floor_m": floor_m,
        "validation_error_m": None if not val_doughs else best_err,
        "validation_curve_m": None if not val_doughs else curve,
        "train_doughs": [d.dough_id for d in fit_doughs],
        "validation_doughs": [d.dough_id for d in val_doughs],
        "train_pairs": len(one),
        "unrolled_pairs": len(extra),
        "train_time_s": time.perf_counter() - t0,
        "threads": threads,
    }
    return model


def _footprint_l1(network: Any, data: _Samples, rows: NDArray[np.intp], foot: float) -> Any:
    """Mean |prediction - measured| over the footprint cells of a batch, as ``k_step_error``.

    The prediction is clipped at 0 as the twin clips it; the footprint is where the map before,
    the measured map after or the prediction holds dough (the empty board elsewhere would pull
    the correction towards zero everywhere, and an L1 loss then settles on no correction).
    """
    import torch

    out = network(torch.from_numpy(data.x[rows]))
    pred = torch.relu(torch.from_numpy(data.offset[rows]) + out)
    target = torch.from_numpy(data.target[rows])
    with torch.no_grad():
        mask = (torch.from_numpy(data.before[rows]) > foot) | (target > foot) | (pred > foot)
    n = mask.sum().clamp(min=1)
    return ((pred - target).abs() * mask).sum() / n


def _state_copy(network: Any) -> dict[str, Any]:
    return {k: v.detach().clone() for k, v in network.state_dict().items()}
