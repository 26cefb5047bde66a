"""The one-step predictor (paper 5): where the highest point will be after a press.

Two models share one file format, one feature frame and one ``Predictor``:

- ``model="heatmap"`` (the default, beyond the paper; ``pinsa.learning.heatmap``): a small
  convolutional network gives a probability for each cell of the 35 x 35 matrix, reading the
  scan and (``twin=True``) a dough model's forecast of the press; the answer is the point of
  least expected distance. It beats the paper's 2.3 cm, where the paper's network cannot on our
  data (measured by ``pinsa train``, which reports both).
- ``model="mlp"``: the paper's network. Input: the 35 x 35 height matrix of 1 cm squares centred
  on the dough's centroid, plus the press xy: 1227 values. One hidden layer of 128 ReLU units,
  2 outputs (the xy of the highest point after the press). Trained with MSE and Adam.

Choices beyond the paper for both:

- press xy and target are relative to the centroid, and every input is scaled to order one
  (heights / 2 cm, xy / 5 cm), so one learning rate suits all inputs;
- ``frame="hand"`` (the default) expresses the height matrix, press and target in the hand's frame
  (axes along and across the yaw the press is made with, which follows the dough's spine), so a
  dough seen at any yaw looks the same to the network and the hand always comes from the same
  side. ``frame="board"`` is the paper's board-aligned matrix;
- for the MLP, ``prior="excluding"``: the 2 outputs are a correction added to a hand-made prior,
  the highest point of the cloud outside a disc of ``prior_radius_m`` around the press (the second
  baseline of ``pinsa train``). A plain MLP regressing the xy of an argmax from ~2000 presses does
  worse than simply taking the highest point, because it has to relearn the argmax; with the prior
  it only learns where the press moves the peak. ``prior="none"`` is the paper's plain regression.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.errors import InputError, PerceptionError
from pinsa.types import DoughCloud, DoughState

if TYPE_CHECKING:
    from pinsa.sim.dough import DoughParams

MODEL_FORMAT_VERSION = 2
MODEL_KIND = "pinsa-next-highest"
#: The kind format_version 1 files carry (MLP only), so they get a version message.
LEGACY_KINDS = ("pinsa-next-highest-mlp",)
MODELS = ("heatmap", "mlp")
TRAIN_HINT = "train one with: pinsa collect --out data.h5 && pinsa train data.h5 --out {path}"

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class FeatureSpec:
    """How a dough state and a press become the network's input.

    Attributes:
        cells: the height matrix is cells x cells (35 in the paper).
        cell_m: side of one square (1 cm in the paper).
        method: height-map method, ``bin`` (fast) or ``delaunay`` (the paper's).
        frame: ``hand`` (axes along the press yaw) or ``board`` (the paper's axes).
        height_scale_m: heights are divided by this.
        xy_scale_m: centroid-relative xy (press and target) are divided by this.
        hidden: hidden ReLU units (128 in the paper).
        prior: ``excluding`` (outputs correct the highest point outside the pressed disc) or
            ``none`` (outputs are the xy, as in the paper).
        prior_radius_m: radius of the pressed disc the prior excludes.
        model: ``heatmap`` (beyond the paper) or ``mlp`` (the paper's network).
        twin: the heat map also reads a dough model's forecast of the press.
        width: channels of the heat-map network's convolutions.
    """

    cells: int = 35
    cell_m: float = 0.01
    method: str = "bin"
    frame: str = "hand"
    height_scale_m: float = 0.02
    xy_scale_m: float = 0.05
    hidden: int = 128
    prior: str = "excluding"
    prior_radius_m: float = 0.01
    model: str = "heatmap"
    twin: bool = True
    width: int = 16

    @property
    def n_inputs(self) -> int:
        """cells^2 + 2 (1227 in the paper)."""
        return self.cells * self.cells + 2

    def validate(self) -> None:
        """Check the spec.

        Raises:
            InputError: a value out of range.
        """
        if self.cells < 3 or self.cells % 2 == 0:
            raise InputError(f"feature cells must be odd and >= 3, got {self.cells}")
        if self.method not in ("bin", "delaunay"):
            raise InputError(f"height-map method must be 'bin' or 'delaunay', got {self.method!r}")
        if self.frame not in ("hand", "board"):
            raise InputError(f"feature frame must be 'hand' or 'board', got {self.frame!r}")
        if not (self.cell_m > 0 and self.height_scale_m > 0 and self.xy_scale_m > 0):
            raise InputError("cell_m, height_scale_m and xy_scale_m must be positive")
        if self.hidden < 1:
            raise InputError(f"hidden units must be >= 1, got {self.hidden}")
        if self.prior not in ("excluding", "none"):
            raise InputError(f"prior must be 'excluding' or 'none', got {self.prior!r}")
        if not self.prior_radius_m >= 0:
            raise InputError(f"prior_radius_m must be >= 0, got {self.prior_radius_m}")
        if self.model not in MODELS:
            names = ", ".join(MODELS)
            raise InputError(f"predictor model must be one of {names}, got {self.model!r}")
        if self.width < 1:
            raise InputError(f"heat-map width must be >= 1, got {self.width}")


def _rot(angle_rad: float) -> F64:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


def frame_rotation(spec: FeatureSpec, yaw_rad: float) -> F64:
    """The 2x2 rotation R with ``xy_board - centroid = R @ xy_feature``."""
    return _rot(yaw_rad) if spec.frame == "hand" else np.eye(2)


def features(
    spec: FeatureSpec,
    points_m: ArrayLike,
    centroid_xy_m: ArrayLike,
    yaw_rad: float,
    press_xy_m: ArrayLike,
) -> NDArray[np.float32]:
    """The network input for one press: scaled height matrix (row-major) and press xy.

    Args:
        spec: the feature layout.
        points_m: (N, 3) dough points in the board frame.
        centroid_xy_m: centre of the height matrix (the dough's centroid).
        yaw_rad: the hand yaw of the press (used by ``frame="hand"``).
        press_xy_m: board-frame press point.

    Returns:
        (cells^2 + 2,) float32.
    """
    from pinsa.perception.heightmap import height_map

    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centroid_xy_m, dtype=np.float64)
    R = frame_rotation(spec, yaw_rad)
    local = pts.copy()
    local[:, :2] = (pts[:, :2] - c) @ R  # rows times R == R^T applied to each point
    if spec.method == "delaunay":
        Z = height_map(local, (0.0, 0.0), spec.cells, spec.cell_m, method="delaunay")
    else:
        Z = height_map(local, (0.0, 0.0), spec.cells, spec.cell_m, method="bin")
    press = R.T @ (np.asarray(press_xy_m, dtype=np.float64) - c)
    out = np.empty(spec.n_inputs, dtype=np.float32)
    out[:-2] = np.asarray(Z, dtype=np.float64).ravel() / spec.height_scale_m
    out[-2:] = press / spec.xy_scale_m
    return out


def unscale_features(spec: FeatureSpec, x: NDArray[np.float32]) -> tuple[F64, F64]:
    """A ``features`` row back in metres: the (cells, cells) height matrix and the press xy."""
    n = spec.cells
    matrix = np.asarray(x[:-2], dtype=np.float64).reshape(n, n) * spec.height_scale_m
    return matrix, np.asarray(x[-2:], dtype=np.float64) * spec.xy_scale_m


def encode_target(
    spec: FeatureSpec, target_xy_m: ArrayLike, centroid_xy_m: ArrayLike, yaw_rad: float
) -> NDArray[np.float32]:
    """A board-frame target xy as the network's scaled, centroid-relative output."""
    R = frame_rotation(spec, yaw_rad)
    rel = R.T @ (np.asarray(target_xy_m, dtype=np.float64) - np.asarray(centroid_xy_m))
    return (rel / spec.xy_scale_m).astype(np.float32)


def decode_output(
    spec: FeatureSpec, output: ArrayLike, centroid_xy_m: ArrayLike, yaw_rad: float
) -> F64:
    """The inverse of ``encode_target``: network output -> board-frame xy."""
    R = frame_rotation(spec, yaw_rad)
    rel = np.asarray(output, dtype=np.float64) * spec.xy_scale_m
    return np.asarray(centroid_xy_m, dtype=np.float64) + R @ rel


def highest_excluding(
    cloud: DoughCloud, press_xy_m: ArrayLike, radius_m: float
) -> tuple[float, float]:
    """The highest point (as ``perception.measure`` finds it) outside a disc around the press.

    Falls back to the highest point of the whole cloud when too little lies outside the disc.
    """
    from pinsa.perception.measure import measure

    p = np.asarray(cloud.points_m, dtype=np.float64)
    px, py = (float(v) for v in np.asarray(press_xy_m, dtype=np.float64).reshape(2))
    keep = np.hypot(p[:, 0] - px, p[:, 1] - py) > radius_m
    if keep.sum() >= 30:
        try:
            return measure(DoughCloud(p[keep], cloud.plane, cloud.n_roi_points)).highest_xy_m
        except PerceptionError:
            pass
    return measure(cloud).highest_xy_m


def prior_output(
    spec: FeatureSpec,
    cloud: DoughCloud,
    centroid_xy_m: ArrayLike,
    yaw_rad: float,
    press_xy_m: ArrayLike,
) -> NDArray[np.float32]:
    """The prior the network's outputs are added to, in output units (zeros for no prior)."""
    if spec.prior == "none":
        return np.zeros(2, dtype=np.float32)
    xy = highest_excluding(cloud, press_xy_m, spec.prior_radius_m)
    return encode_target(spec, xy, centroid_xy_m, yaw_rad)


def weights_checksum(state_dict: dict[str, Any]) -> str:
    """SHA-256 over the names, shapes and bytes of a network's tensors, in name order."""
    import hashlib

    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}:{tuple(t.shape)}:{t.dtype};".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def build_network(spec: FeatureSpec) -> Any:
    """The paper's MLP (n_inputs -> hidden ReLU -> 2), or the heat-map network."""
    import torch

    if spec.model == "heatmap":
        from pinsa.learning.heatmap import build_heatmap_network

        return build_heatmap_network(spec)

    return torch.nn.Sequential(
        torch.nn.Linear(spec.n_inputs, spec.hidden),
        torch.nn.ReLU(),
        torch.nn.Linear(spec.hidden, 2),
    )


class Predictor:
    """A trained next-highest-point predictor, ready for the ``nn-greedy`` strategy.

    Example (needs a model from ``pinsa train``)::

        predictor = Predictor.load("out/model.pt")
        x, y = predictor.predict_next_highest(state, state.highest_xy_m)
    """

    def __init__(
        self,
        network: Any,
        spec: FeatureSpec,
        info: dict[str, Any] | None = None,
        twin_params: DoughParams | None = None,
    ):
        self.network = network.eval()
        self.spec = spec
        self.info = dict(info or {})
        self.twin_params = twin_params

    def predict_next_highest(
        self, state: DoughState, press_xy_m: ArrayLike, yaw_rad: float | None = None
    ) -> tuple[float, float]:
        """Where the highest point will be after pressing ``state``'s dough at ``press_xy_m``.

        Args:
            state: the dough as last measured (its cloud, centroid and spine).
            press_xy_m: board-frame press point (for nn-greedy: ``state.highest_xy_m``).
            yaw_rad: the press's hand yaw (default ``state.yaw_rad``, what the strategies use).

        Returns:
            Board-frame (x, y) in metres.
        """
        yaw = state.yaw_rad if yaw_rad is None else float(yaw_rad)
        pts, c = state.cloud.points_m, state.centroid_xy_m
        x = features(self.spec, pts, c, yaw, press_xy_m)
        if self.spec.model == "heatmap":
            from pinsa.learning.heatmap import add_candidates, heatmap_inputs

            base, peak = heatmap_inputs(
                self.spec,
                *unscale_features(self.spec, x),
                pts,
                c,
                yaw,
                press_xy_m,
                self.twin_params,
            )
            excl = highest_excluding(state.cloud, press_xy_m, self.spec.prior_radius_m)
            inp = add_candidates(self.spec, base, c, yaw, excl, peak)
            rel = self.predict_heatmap(inp[None])[0]
            xy = np.asarray(c, dtype=np.float64) + frame_rotation(self.spec, yaw) @ rel
        else:
            prior = prior_output(self.spec, state.cloud, c, yaw, press_xy_m)
            out = self.predict_scaled(x[None, :], prior[None, :])[0]
            xy = decode_output(self.spec, out, c, yaw)
        return float(xy[0]), float(xy[1])

    def predict_scaled(self, X: ArrayLike, prior: ArrayLike) -> NDArray[np.float32]:
        """MLP outputs in scaled feature-frame units: the network on (n, n_inputs) + the prior."""
        import torch

        with torch.no_grad():
            t = torch.as_tensor(np.asarray(X, dtype=np.float32))
            out = self.network(t).numpy()
        return np.asarray(out + np.asarray(prior, dtype=np.float32), dtype=np.float32)

    def heatmap_probs(self, inputs: ArrayLike, batch: int = 256) -> F64:
        """(n, cells^2) probabilities of the heat-map network on (n, C, cells, cells) inputs."""
        import torch

        from pinsa.learning.heatmap import softmax

        x = np.asarray(inputs, dtype=np.float32)
        out = []
        with torch.no_grad():
            for k in range(0, len(x), batch):
                out.append(softmax(self.network(torch.as_tensor(x[k : k + batch])).numpy()))
        return np.concatenate(out) if out else np.zeros((0, self.spec.cells**2))

    def predict_heatmap(self, inputs: ArrayLike) -> F64:
        """(n, 2) feature-frame answers (metres from the centroid) of the heat-map network."""
        from pinsa.learning.heatmap import geometric_median

        return geometric_median(self.spec, self.heatmap_probs(inputs))

    def save(self, path: str | Path, info: dict[str, Any] | None = None) -> None:
        """Write the weights and metadata atomically (a torch file of tensors and plain values).

        Raises:
            InputError: the folder cannot be written.
        """
        import io

        import torch

        from pinsa.atomic import write_bytes_atomic

        state = self.network.state_dict()
        doc = {
            "format_version": MODEL_FORMAT_VERSION,
            "kind": MODEL_KIND,
            "spec": asdict(self.spec),
            "state_dict": state,
            "weights_sha256": weights_checksum(state),
            "twin_params": None if self.twin_params is None else asdict(self.twin_params),
            "info": dict(info if info is not None else self.info),
        }
        buf = io.BytesIO()
        torch.save(doc, buf)
        write_bytes_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path | None) -> Predictor:
        """Load a model written by ``pinsa train``.

        Raises:
            InputError: no path, a missing or unreadable file, not a pinsa model, an unknown
                ``format_version``, or weights that do not fit the stored layout.
        """
        import torch

        if path is None:
            raise InputError("no predictor model given; " + TRAIN_HINT.format(path="model.pt"))
        path = Path(path)
        hint = TRAIN_HINT.format(path=path)
        if not path.is_file():
            raise InputError(f"{path}: predictor model not found; {hint}")
        try:
            # weights_only: a model file holds tensors and plain values, never code to run
            doc = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many types for a bad file
            raise InputError(
                f"{path}: not a readable pinsa model ({type(exc).__name__}); {hint}"
            ) from None
        if not isinstance(doc, dict) or doc.get("kind") not in (MODEL_KIND, *LEGACY_KINDS):
            raise InputError(f"{path}: not a pinsa predictor model; {hint}")
        version = doc.get("format_version")
        if version != MODEL_FORMAT_VERSION:
            raise InputError(
                f"{path}: model format_version {version} is not supported (this pinsa reads "
                f"{MODEL_FORMAT_VERSION}); {hint}"
            )
        for key in ("spec", "state_dict", "weights_sha256", "twin_params", "info"):
            if key not in doc:
                raise InputError(f"{path}: model is missing field {key!r}; {hint}")
        try:
            spec = FeatureSpec(**doc["spec"])
        except TypeError as exc:
            raise InputError(f"{path}: model field 'spec' is invalid ({exc}); {hint}") from None
        spec.validate()
        twin_params = None
        if doc["twin_params"] is not None:
            from pinsa.config import from_table
            from pinsa.errors import ConfigError
            from pinsa.sim.dough import DoughParams

            try:
                # tuples as TOML arrays (lists), the form from_table reads
                table = json.loads(json.dumps(doc["twin_params"]))
                twin_params = from_table(DoughParams, table, f"{path} twin_params")
            except (ConfigError, TypeError, ValueError) as exc:
                raise InputError(f"{exc}; {hint}") from None
        try:
            intact = weights_checksum(doc["state_dict"]) == doc["weights_sha256"]
        except (AttributeError, TypeError):
            intact = False
        if not intact:
            raise InputError(f"{path}: model weights are corrupt (checksum mismatch); {hint}")
        network = build_network(spec)
        try:
            network.load_state_dict(doc["state_dict"])
        except (RuntimeError, KeyError, TypeError, AttributeError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(f"{path}: model weights do not fit ({first}); {hint}") from None
        info = doc["info"] if isinstance(doc["info"], dict) else {}
        return cls(network, spec, info, twin_params)
