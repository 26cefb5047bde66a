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
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.config import from_table, split_legacy_dough
from pinsa.dough import DoughParams, HandParams
from pinsa.errors import ConfigError, InputError
from pinsa.learning.features import (
    FeatureSpec,
    decode_output,
    features,
    frame_rotation,
    highest_excluding,
    prior_output,
    unscale_features,
)
from pinsa.learning.heatmap import (
    add_candidates,
    build_heatmap_network,
    geometric_median,
    heatmap_inputs,
    softmax,
)
from pinsa.types import DoughState

MODEL_FORMAT_VERSION = 2
MODEL_KIND = "pinsa-next-highest"
#: The kind format_version 1 files carry (MLP only), so they get a version message.
LEGACY_KINDS = ("pinsa-next-highest-mlp",)
TRAIN_HINT = "train one with: pinsa collect --out data.h5 && pinsa train data.h5 --out {path}"

F64 = NDArray[np.float64]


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
        twin_hand: HandParams | None = None,
    ):
        self.network = network.eval()
        self.spec = spec
        self.info = dict(info or {})
        self.twin_params = twin_params
        self.twin_hand = twin_hand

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
            base, peak = heatmap_inputs(
                self.spec,
                *unscale_features(self.spec, x),
                pts,
                c,
                yaw,
                press_xy_m,
                self.twin_params,
                self.twin_hand,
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

        x = np.asarray(inputs, dtype=np.float32)
        out = []
        with torch.no_grad():
            for k in range(0, len(x), batch):
                out.append(softmax(self.network(torch.as_tensor(x[k : k + batch])).numpy()))
        return np.concatenate(out) if out else np.zeros((0, self.spec.cells**2))

    def predict_heatmap(self, inputs: ArrayLike) -> F64:
        """(n, 2) feature-frame answers (metres from the centroid) of the heat-map network."""
        return geometric_median(self.spec, self.heatmap_probs(inputs))

    def save(self, path: str | Path, info: dict[str, Any] | None = None) -> None:
        """Write the weights and metadata atomically (a torch file of tensors and plain values).

        Raises:
            InputError: the folder cannot be written.
        """
        from pinsa.atomic import write_bytes_atomic

        write_bytes_atomic(path, self.to_bytes(info))

    def to_bytes(self, info: dict[str, Any] | None = None) -> bytes:
        """The model file's content (what ``save`` writes), for a writer of several files."""
        import io

        import torch

        state = self.network.state_dict()
        doc = {
            "format_version": MODEL_FORMAT_VERSION,
            "kind": MODEL_KIND,
            "spec": asdict(self.spec),
            "state_dict": state,
            "weights_sha256": weights_checksum(state),
            "twin_params": None if self.twin_params is None else asdict(self.twin_params),
            "twin_hand": None if self.twin_hand is None else asdict(self.twin_hand),
            "info": dict(info if info is not None else self.info),
        }
        buf = io.BytesIO()
        torch.save(doc, buf)
        return buf.getvalue()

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
        twin_params, twin_hand = None, None
        if doc["twin_params"] is not None:
            try:
                # tuples as TOML arrays (lists), the form from_table reads; a model saved before
                # the hand had its own section keeps the hand's keys in twin_params
                table, hand_table = split_legacy_dough(json.loads(json.dumps(doc["twin_params"])))
                if doc.get("twin_hand") is not None:
                    hand_table = json.loads(json.dumps(doc["twin_hand"]))
                twin_params = from_table(DoughParams, table, f"{path} twin_params")
                twin_hand = from_table(HandParams, hand_table, f"{path} twin_hand")
            except (ConfigError, TypeError, ValueError, AttributeError) as exc:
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
        return cls(network, spec, info, twin_params, twin_hand)
