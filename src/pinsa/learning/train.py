"""``pinsa train``: fit the one-step predictor on a press dataset, split by dough, with baselines.

Every scan of the dataset is measured with ``perception.measure`` (the same code the loop runs),
so the target is the highest point the camera would report after the press. The doughs (never
single presses) are split into train, validation and test: presses of one dough are strongly
correlated, and a split by press would leak them into the test set. The validation doughs pick the
epoch to keep; the test doughs are used once, at the end, for the predictor and both baselines:

- ``highest_before``: the highest point before the press (what Greedy would press next without
  any prediction);
- ``highest_before_excluding_pressed``: the highest point before the press outside a disc around
  the press point, the disc radius chosen on the training doughs.

- ``twin_highest`` (heat map with twin): the highest point of the dough model after the press
  is simulated on it, the forecast the heat map reads.

The default model is the heat map (``pinsa.learning.heatmap``); ``--model mlp`` trains the paper's
network as a correction to the second baseline (``prior="excluding"``). Either way the paper's
plain network (``prior="none"``) is trained on the same split too and its test error reported
beside, so what each choice gains is measured, not claimed. The kept epoch is the one with the
lowest mean validation error (epoch 0, the untrained network, included), and training stops after
``patience`` epochs without a better one.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinsa.atomic import check_output_path, json_bytes, write_files_atomic
from pinsa.config import from_table, split_legacy_dough
from pinsa.dough import DoughParams, HandParams
from pinsa.errors import InputError, PerceptionError
from pinsa.learning.dataset import PressDataset, load_dataset
from pinsa.learning.features import (
    FeatureSpec,
    decode_output,
    encode_target,
    features,
    highest_excluding,
    unscale_features,
)
from pinsa.learning.heatmap import add_candidates, heatmap_inputs, soft_target
from pinsa.learning.predictor import MODEL_FORMAT_VERSION, Predictor, build_network
from pinsa.outputs import MODEL_PT, PNG, TRAIN_REPORT
from pinsa.perception.measure import measure
from pinsa.types import DoughState

PAPER_TEST_ERROR_M = 0.023
#: (epochs, learning rate) of each model when the job leaves them out.
MODEL_DEFAULTS = {"heatmap": (40, 1e-3), "mlp": (200, 1e-3)}
EXCLUDE_RADII_M = (0.005, 0.01, 0.015, 0.02, 0.03, 0.04)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class TrainJob:
    """What ``pinsa train`` does.

    Attributes:
        dataset_path: a dataset from ``pinsa collect``.
        model_path: the model file to write; ``<stem>.json`` and ``<stem>_loss.png`` go beside it.
        epochs: passes over the training presses (None: 40 for the heat map, 200 for the MLP).
        seed: seeds the split, the initial weights and the batch order.
        test_fraction: share of the doughs held out for the test.
        val_fraction: share of the doughs held out to pick the epoch.
        batch_size: presses per Adam step.
        learning_rate: Adam's step size (None: 1e-3 for both models).
        weight_decay: L2 penalty (Adam's ``weight_decay``).
        frame: ``hand`` or ``board`` (see ``pinsa.learning.predictor``).
        method: height-map method of the inputs, ``bin`` or ``delaunay``.
        hidden: hidden units (128 in the paper).
        model: ``heatmap`` (beyond the paper) or ``mlp`` (the paper's network).
        twin: the heat map also reads the dough model's forecast of each press.
        width: channels of the heat map's convolutions.
        patience: stop after this many epochs without a better validation error.
        prior: ``excluding`` (learn a correction to the second baseline) or ``none`` (the
            paper's plain regression).
        compare_plain: also train the plain network on the same split and report its error.
        threads: torch CPU threads during training.
        progress: a progress bar over epochs on stderr.
        dough_model: a fitted physical model (``pinsa fit``'s ``.toml``) for the heat map's
            twin; None: the ``[dough]`` and ``[hand]`` the dataset was collected with.
        force: replace files at ``model_path`` (and beside it) not of their kind
            (``pinsa.outputs``).
    """

    dataset_path: str | Path
    model_path: str | Path
    epochs: int | None = None
    seed: int = 0
    test_fraction: float = 0.2
    val_fraction: float = 0.1
    batch_size: int = 64
    learning_rate: float | None = None
    weight_decay: float = 1e-4
    frame: str = "hand"
    method: str = "bin"
    hidden: int = 128
    model: str = "heatmap"
    twin: bool = True
    width: int = 16
    patience: int = 20
    prior: str = "excluding"
    compare_plain: bool = True
    threads: int = 1
    progress: bool = False
    dough_model: str | Path | None = None
    force: bool = False


@dataclass(frozen=True, eq=False)
class PreparedData:
    """Inputs, targets and baseline answers for every usable press of a dataset.

    Attributes:
        X: (n, n_inputs) network inputs.
        Y: (n, 2) scaled targets in the feature frame.
        target_xy_m: (n, 2) board-frame highest point after the press.
        centroid_xy_m: (n, 2) centroid before the press (the matrix's centre).
        yaw_rad: (n,) press yaw.
        press_xy_m: (n, 2) press point.
        highest_before_xy_m: (n, 2) highest point before the press.
        dough_id: (n,) dough of each press.
        sample_index: (n,) index of each press in the dataset.
        before_cloud: (n,) dataset cloud index of the scan before.
        dropped: presses skipped because a scan could not be measured.
        inputs: (n, C, cells, cells) heat-map inputs (None for the MLP).
        twin_xy_m: (n, 2) the twin's highest point after the press (NaN without twin).
    """

    X: NDArray[np.float32]
    Y: NDArray[np.float32]
    target_xy_m: F64
    centroid_xy_m: F64
    yaw_rad: F64
    press_xy_m: F64
    highest_before_xy_m: F64
    dough_id: NDArray[np.int64]
    sample_index: NDArray[np.int64]
    before_cloud: NDArray[np.int64]
    dropped: int
    inputs: NDArray[np.float32] | None = None
    twin_xy_m: F64 | None = None


def twin_model_of(dataset: PressDataset) -> tuple[DoughParams, HandParams]:
    """The dough model and hand of the station the dataset was collected on (the twin's).

    A dataset collected before the hand had its own section keeps the hand in ``[dough]``.

    Raises:
        InputError: the dataset's station config has no readable ``dough`` section.
    """
    try:
        doc = json.loads(dataset.meta.station_json)
        table, hand_table = split_legacy_dough(doc["dough"])
        hand_table = doc.get("hand", hand_table)
    except (ValueError, KeyError, TypeError, AttributeError):
        raise InputError(
            "the dataset's station_json has no dough section; recollect it with pinsa collect"
        ) from None
    return (
        from_table(DoughParams, table, "dataset station_json [dough]"),
        from_table(HandParams, hand_table, "dataset station_json [hand]"),
    )


def prepare(
    dataset: PressDataset,
    spec: FeatureSpec,
    progress: bool = False,
    twin_model: tuple[DoughParams, HandParams] | None = None,
) -> PreparedData:
    """Measure every scan once and build the network's inputs and targets.

    Args:
        dataset: a loaded dataset.
        spec: the feature layout (``spec.model == "heatmap"`` also builds the heat-map inputs,
            with the dataset's own dough model as the twin).
        progress: a progress bar over the presses on stderr (the slow part before training:
            ~17 ms a press).
        twin_model: the twin's dough and hand (None: the dataset's own).

    Returns:
        The prepared arrays (presses whose scans cannot be measured are dropped and counted).
    """
    states: dict[int, DoughState | None] = {}

    def state(i: int) -> DoughState | None:
        if i not in states:
            try:
                states[i] = measure(dataset.cloud(i))
            except PerceptionError:
                states[i] = None
        return states[i]

    heat = spec.model == "heatmap"
    twin_params, twin_hand = (
        (twin_model or twin_model_of(dataset)) if heat and spec.twin else (None, None)
    )
    rows: list[int] = []
    X, Y, tgt, cen, yaw, hb = [], [], [], [], [], []
    inputs, twin_xy = [], []
    from tqdm import tqdm

    samples = tqdm(
        range(dataset.n_samples),
        desc="features",
        unit="press",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    for i in samples:
        b, a = state(int(dataset.cloud_before[i])), state(int(dataset.cloud_after[i]))
        if b is None or a is None:
            continue
        y = float(dataset.yaw_rad[i])
        press = dataset.press_xy_m[i]
        x = features(spec, b.cloud.points_m, b.centroid_xy_m, y, press)
        X.append(x)
        Y.append(encode_target(spec, a.highest_xy_m, b.centroid_xy_m, y))
        if heat:
            inp, peak = heatmap_inputs(
                spec,
                *unscale_features(spec, x),
                b.cloud.points_m,
                b.centroid_xy_m,
                y,
                press,
                twin_params,
                twin_hand,
            )
            inputs.append(inp)
            twin_xy.append(peak if peak is not None else (np.nan, np.nan))
        tgt.append(a.highest_xy_m)
        cen.append(b.centroid_xy_m)
        yaw.append(y)
        hb.append(b.highest_xy_m)
        rows.append(i)
    idx = np.asarray(rows, dtype=np.int64)
    n_in = spec.n_inputs
    return PreparedData(
        X=np.asarray(X, dtype=np.float32).reshape(-1, n_in),
        Y=np.asarray(Y, dtype=np.float32).reshape(-1, 2),
        target_xy_m=np.asarray(tgt, dtype=np.float64).reshape(-1, 2),
        centroid_xy_m=np.asarray(cen, dtype=np.float64).reshape(-1, 2),
        yaw_rad=np.asarray(yaw, dtype=np.float64),
        press_xy_m=dataset.press_xy_m[idx].reshape(-1, 2),
        highest_before_xy_m=np.asarray(hb, dtype=np.float64).reshape(-1, 2),
        dough_id=dataset.dough_id[idx],
        sample_index=idx,
        before_cloud=dataset.cloud_before[idx],
        dropped=dataset.n_samples - len(idx),
        inputs=np.asarray(inputs, dtype=np.float32) if heat else None,
        twin_xy_m=np.asarray(twin_xy, dtype=np.float64).reshape(-1, 2)
        if heat and spec.twin
        else None,
    )


def split_by_dough(
    dough_id: NDArray[np.int64], test_fraction: float, val_fraction: float, seed: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Split press indices so that no dough is in two of train, validation and test.

    Returns:
        (train, val, test) index arrays into ``dough_id``.

    Raises:
        InputError: fewer than 3 doughs.

    Example:
        >>> tr, va, te = split_by_dough(np.repeat(np.arange(10), 3), 0.2, 0.1, seed=0)
        >>> len(tr), len(va), len(te)
        (21, 3, 6)
    """
    doughs = np.unique(dough_id)
    if len(doughs) < 3:
        raise InputError(
            f"the dataset has {len(doughs)} dough(s); a split by dough needs at least 3 "
            "(collect more presses)"
        )
    order = np.random.default_rng([seed, 0x5B117]).permutation(doughs)
    n_test = min(max(1, round(test_fraction * len(doughs))), len(doughs) - 2)
    n_val = min(max(1, round(val_fraction * len(doughs))), len(doughs) - n_test - 1)
    test_d, val_d = order[:n_test], order[n_test : n_test + n_val]
    test = np.flatnonzero(np.isin(dough_id, test_d))
    val = np.flatnonzero(np.isin(dough_id, val_d))
    train = np.flatnonzero(~np.isin(dough_id, np.concatenate([test_d, val_d])))
    return train, val, test


def _errors(pred_xy: F64, true_xy: F64) -> F64:
    return np.asarray(np.hypot(*(pred_xy - true_xy).T), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class TrainResult:
    """The trained model, its test error next to the baselines, and where it was written."""

    model_path: Path
    json_path: Path
    png_path: Path
    test_error_m: float
    baseline_highest_m: float
    baseline_excluding_m: float
    exclude_radius_m: float
    n_train: int
    n_val: int
    n_test: int
    duration_s: float
    report: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """The human-readable summary printed by the CLI."""
        r = self.report
        sizes = r["sizes"]
        return "\n".join(
            [
                f"pinsa train: {sizes['n_samples']} presses on {sizes['n_doughs']} doughs "
                f"(train {self.n_train}/{sizes['train_doughs']}, val {self.n_val}/"
                f"{sizes['val_doughs']}, test {self.n_test}/{sizes['test_doughs']} "
                "presses/doughs)",
                f"  test error       {self.test_error_m * 100:.2f} cm, median "
                f"{r['test_error_median_m'] * 100:.2f} cm ({r['model']}; paper "
                f"{PAPER_TEST_ERROR_M * 100:.1f} cm)",
                f"  baselines        highest before {self.baseline_highest_m * 100:.2f} cm; "
                f"excluding the pressed region (r = {self.exclude_radius_m * 100:.0f} cm) "
                f"{self.baseline_excluding_m * 100:.2f} cm"
                + (
                    f"; the twin's highest {r['baselines']['twin_highest_m'] * 100:.2f} cm"
                    if r["baselines"].get("twin_highest_m") is not None
                    else ""
                ),
                *(
                    [
                        f"  paper's network  (plain MLP, same split) "
                        f"{r['plain_paper_network']['test_error_m'] * 100:.2f} cm"
                    ]
                    if r.get("plain_paper_network")
                    else []
                ),
                f"  training         {r['epochs']} epochs, best {r['best_epoch']}, "
                f"{r['train_time_s']:.1f} s (+ {r['prepare_time_s']:.1f} s features)",
                f"  wrote            {self.model_path}, {self.json_path}, {self.png_path}",
            ]
        )


def side_paths(model_path: Path) -> tuple[Path, Path]:
    """Where MODEL.json and the loss curve go for a model file."""
    return model_path.with_suffix(".json"), model_path.with_name(model_path.stem + "_loss.png")


def run_train(job: TrainJob) -> TrainResult:
    """Train the predictor on ``job.dataset_path`` and write the model, its JSON and a loss curve.

    Raises:
        InputError: an unreadable dataset, too few presses or doughs, or bad settings.
    """
    import torch

    t_start = time.perf_counter()
    spec, epochs, lr = _checked_settings(job)
    model_path = Path(job.model_path)
    json_path, png_path = side_paths(model_path)
    # before any work: the model, its JSON and its loss curve go beside --out (>= 64 KiB)
    inputs = [("", job.dataset_path), ("--dough-model", job.dough_model)]
    for path, kind in ((model_path, MODEL_PT), (json_path, TRAIN_REPORT), (png_path, PNG)):
        check_output_path(
            path,
            example="model.pt",
            needs_bytes=64 * 1024,
            kind=kind,
            inputs=inputs,
            force=job.force,
        )
    dataset = load_dataset(job.dataset_path)
    fitted = None
    if job.dough_model is not None:
        from pinsa.learning.model_file import load_physical_model

        m = load_physical_model(job.dough_model)
        fitted = (m.dough, m.hand)
    data = prepare(dataset, spec, progress=job.progress, twin_model=fitted)
    if len(data.X) < 10:
        raise InputError(
            f"{job.dataset_path}: {len(data.X)} usable presses; training needs at least 10"
        )
    train, val, test = split_by_dough(data.dough_id, job.test_fraction, job.val_fraction, job.seed)
    radius, radius_scores = _choose_radius(dataset, data, train)
    spec = replace(spec, prior_radius_m=radius)
    excl_xy = np.array(
        [
            highest_excluding(dataset.cloud(int(c)), p, radius)
            for c, p in zip(data.before_cloud, data.press_xy_m, strict=True)
        ]
    ).reshape(-1, 2)
    if data.inputs is not None:
        data = dataclasses.replace(data, inputs=_with_candidates(spec, data, excl_xy))
    use_prior = spec.model == "mlp" and spec.prior == "excluding"
    P = _encode_all(spec, excl_xy, data) if use_prior else np.zeros_like(data.Y)
    twin = spec.model == "heatmap" and spec.twin
    twin_params, twin_hand = (fitted or twin_model_of(dataset)) if twin else (None, None)
    t_prepared = time.perf_counter()

    threads = torch.get_num_threads()
    torch.set_num_threads(job.threads)
    try:
        if spec.model == "heatmap":
            network, curve, best_epoch = _fit_heatmap(job, spec, data, train, val, epochs, lr)
        else:
            network, curve, best_epoch = _fit(job, spec, data.X, data.Y, P, train, val, epochs, lr)
        plain: dict[str, Any] | None = None
        if job.compare_plain and not (spec.model == "mlp" and spec.prior == "none"):
            plain = _fit_plain_paper_network(job, spec, data, (train, val, test))
    finally:
        torch.set_num_threads(threads)
    t_trained = time.perf_counter()
    predictor = Predictor(network, spec, twin_params=twin_params, twin_hand=twin_hand)

    test_err = _errors(_predict_xy(spec, predictor, data, P, test), data.target_xy_m[test])
    train_err = _errors(_predict_xy(spec, predictor, data, P, train), data.target_xy_m[train])
    baselines = _baselines(data, excl_xy, test, radius, radius_scores)
    report: dict[str, Any] = {
        "format_version": MODEL_FORMAT_VERSION,
        "model_path": str(model_path),
        "dataset": str(job.dataset_path),
        "dataset_checksum_sha256": dataset.checksum(),
        "test_error_m": float(test_err.mean()),
        "test_error_median_m": float(np.median(test_err)),
        "test_error_p90_m": float(np.percentile(test_err, 90)),
        "train_error_m": float(train_err.mean()),
        "paper_test_error_m": PAPER_TEST_ERROR_M,
        "baselines": baselines,
        "plain_paper_network": plain,
        "sizes": {
            "n_samples": len(data.X),
            "dropped_unmeasurable": data.dropped,
            "n_doughs": len(np.unique(data.dough_id)),
            "train": len(train),
            "val": len(val),
            "test": len(test),
            "train_doughs": len(np.unique(data.dough_id[train])),
            "val_doughs": len(np.unique(data.dough_id[val])),
            "test_doughs": len(np.unique(data.dough_id[test])),
            "test_dough_ids": sorted(int(d) for d in np.unique(data.dough_id[test])),
            "n_inputs": spec.n_inputs,
            "hidden": spec.hidden,
            "parameters": int(sum(p.numel() for p in network.parameters())),
        },
        "seed": job.seed,
        "model": spec.model,
        "epochs": len(curve["val_error_m"]),
        "max_epochs": epochs,
        "best_epoch": best_epoch,
        "settings": {
            k: (str(v) if isinstance(v, Path) else v)
            for k, v in asdict(job).items()
            if k not in ("dataset_path", "model_path")
        },
        "features": asdict(spec),
        "prepare_time_s": t_prepared - t_start,
        "train_time_s": t_trained - t_prepared,
        "curve": curve,
    }
    # the model, its report and its picture land together or not at all
    write_files_atomic(
        {
            model_path: predictor.to_bytes(info={k: v for k, v in report.items() if k != "curve"}),
            json_path: json_bytes(report),
            png_path: loss_png(report),
        }
    )
    return TrainResult(
        model_path=model_path,
        json_path=json_path,
        png_path=png_path,
        test_error_m=report["test_error_m"],
        baseline_highest_m=report["baselines"]["highest_before_m"],
        baseline_excluding_m=report["baselines"]["highest_before_excluding_pressed_m"],
        exclude_radius_m=radius,
        n_train=len(train),
        n_val=len(val),
        n_test=len(test),
        duration_s=time.perf_counter() - t_start,
        report=report,
    )


def _baselines(
    data: PreparedData,
    excl_xy: F64,
    test: NDArray[np.int64],
    radius: float,
    radius_scores: Any,
) -> dict[str, Any]:
    """The test errors of the hand-made answers the predictor is measured against."""
    base_high = _errors(data.highest_before_xy_m[test], data.target_xy_m[test])
    base_excl = _errors(excl_xy[test], data.target_xy_m[test])
    base_centroid = _errors(data.centroid_xy_m[test], data.target_xy_m[test])
    base_twin = None
    if data.twin_xy_m is not None:
        twin_xy = data.twin_xy_m[test]
        # a press the twin could not make forecasts no change: its highest point before
        twin_xy = np.where(np.isnan(twin_xy), data.highest_before_xy_m[test], twin_xy)
        base_twin = _errors(twin_xy, data.target_xy_m[test])
    return {
        "highest_before_m": float(base_high.mean()),
        "highest_before_excluding_pressed_m": float(base_excl.mean()),
        "exclude_radius_m": radius,
        "exclude_radius_train_errors_m": radius_scores,
        "centroid_before_m": float(base_centroid.mean()),
        "twin_highest_m": None if base_twin is None else float(base_twin.mean()),
    }


def _checked_settings(job: TrainJob) -> tuple[FeatureSpec, int, float]:
    """The feature spec, epochs and learning rate of a job, every setting checked first.

    Raises:
        InputError: an unknown model or a setting out of range.
    """
    if job.model not in MODEL_DEFAULTS:
        raise InputError(f"train: --model must be one of {', '.join(MODEL_DEFAULTS)}")
    epochs = job.epochs if job.epochs is not None else MODEL_DEFAULTS[job.model][0]
    lr = job.learning_rate if job.learning_rate is not None else MODEL_DEFAULTS[job.model][1]
    if epochs < 1 or job.batch_size < 1 or not (lr > 0) or job.patience < 1:
        raise InputError("train: epochs, batch_size, learning_rate and patience must be positive")
    if not (0 < job.test_fraction < 1 and 0 < job.val_fraction < 1):
        raise InputError("train: test_fraction and val_fraction must be in (0, 1)")
    spec = FeatureSpec(
        method=job.method,
        frame=job.frame,
        hidden=job.hidden,
        prior=job.prior,
        model=job.model,
        twin=job.twin,
        width=job.width,
    )
    spec.validate()
    return spec, epochs, lr


def _fit_plain_paper_network(
    job: TrainJob,
    spec: FeatureSpec,
    data: PreparedData,
    split: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]],
) -> dict[str, Any]:
    """Train the paper's plain MLP on the same split, for the report's comparison."""
    train, val, test = split
    plain_spec = replace(spec, model="mlp", prior="none")
    zero = np.zeros_like(data.Y)
    plain_epochs, plain_lr = MODEL_DEFAULTS["mlp"]
    plain_epochs = job.epochs if job.epochs is not None else plain_epochs
    plain_lr = job.learning_rate if job.learning_rate is not None else plain_lr
    net_p, curve_p, best_p = _fit(
        job, plain_spec, data.X, data.Y, zero, train, val, plain_epochs, plain_lr
    )
    err_p = _errors(
        _predict_xy(plain_spec, Predictor(net_p, plain_spec), data, zero, test),
        data.target_xy_m[test],
    )
    return {
        "test_error_m": float(err_p.mean()),
        "test_error_median_m": float(np.median(err_p)),
        "best_epoch": best_p,
        "val_error_m": curve_p["val_error_m"],
    }


def _encode_all(spec: FeatureSpec, xy: F64, data: PreparedData) -> NDArray[np.float32]:
    return np.array(
        [
            encode_target(spec, xy[i], data.centroid_xy_m[i], data.yaw_rad[i])
            for i in range(len(xy))
        ],
        dtype=np.float32,
    ).reshape(-1, 2)


def _with_candidates(spec: FeatureSpec, data: PreparedData, excl_xy: F64) -> NDArray[np.float32]:
    """The prepared base channels of every press plus its candidates' blobs."""
    assert data.inputs is not None
    peaks = data.twin_xy_m
    return np.stack(
        [
            add_candidates(
                spec,
                data.inputs[i],
                data.centroid_xy_m[i],
                float(data.yaw_rad[i]),
                excl_xy[i],
                None if peaks is None else peaks[i],
            )
            for i in range(len(excl_xy))
        ]
    )


def _predict_xy(
    spec: FeatureSpec,
    predictor: Predictor,
    data: PreparedData,
    P: NDArray[np.float32],
    idx: NDArray[np.int64],
) -> F64:
    """Board-frame answers of the predictor for the presses ``idx``."""
    if spec.model == "heatmap":
        assert data.inputs is not None
        rel = predictor.predict_heatmap(data.inputs[idx]) / spec.xy_scale_m
    else:
        rel = predictor.predict_scaled(data.X[idx], P[idx]).astype(np.float64)
    return np.array(
        [
            decode_output(spec, o, data.centroid_xy_m[i], data.yaw_rad[i])
            for o, i in zip(rel, idx, strict=True)
        ]
    ).reshape(-1, 2)


def _fit(
    job: TrainJob,
    spec: FeatureSpec,
    X: NDArray[np.float32],
    Y: NDArray[np.float32],
    P: NDArray[np.float32],
    train: NDArray[np.int64],
    val: NDArray[np.int64],
    epochs: int,
    lr: float,
) -> tuple[Any, dict[str, list[float]], int]:
    """Adam on the MSE of ``network(X) + P`` against ``Y``; keep the best validation epoch.

    With a prior the last layer starts at zero, so epoch 0 is the prior itself; the kept epoch
    minimises the mean validation error in metres (the reported metric), epoch 0 included.
    """
    import torch

    torch.manual_seed(job.seed)
    network = build_network(spec)
    if spec.prior != "none":
        torch.nn.init.zeros_(network[-1].weight)
        torch.nn.init.zeros_(network[-1].bias)
    opt = torch.optim.Adam(network.parameters(), lr=lr, weight_decay=job.weight_decay)
    loss_fn = torch.nn.MSELoss()
    Xtr, Ytr, Ptr = (torch.as_tensor(a[train]) for a in (X, Y, P))
    Xva, Yva, Pva = (torch.as_tensor(a[val]) for a in (X, Y, P))
    rng = np.random.default_rng([job.seed, 0xBA7C4])

    def validate() -> tuple[float, float]:
        network.eval()
        with torch.no_grad():
            out = network(Xva) + Pva
            # the frame rotation keeps lengths, so the error is the scaled distance
            err = float(torch.linalg.norm(out - Yva, dim=1).mean()) * spec.xy_scale_m
            return float(loss_fn(out, Yva)), err

    def step(b: Any) -> Any:
        return loss_fn(network(Xtr[b]) + Ptr[b], Ytr[b])

    return _epochs(job, network, opt, step, validate, len(train), epochs, rng)


def _epochs(
    job: TrainJob,
    network: Any,
    opt: Any,
    step: Callable[[Any], Any],
    validate: Callable[[], tuple[float, float]],
    n_train: int,
    epochs: int,
    rng: np.random.Generator,
) -> tuple[Any, dict[str, list[float]], int]:
    """The epoch loop shared by both models: shuffled batches, validation, best epoch, patience.

    Args:
        job: batch size, patience and progress bar.
        network: the torch module being trained.
        opt: its optimiser.
        step: the loss of one batch (a tensor of indices into the training rows).
        validate: (validation loss, mean validation error in metres) of the network now.
        n_train: training rows.
        epochs: the most epochs to run.
        rng: shuffles the batches.
    """
    import torch

    curve: dict[str, list[float]] = {"train_loss": [], "val_loss": [], "val_error_m": []}
    _, err0 = validate()
    best = (err0, 0, copy.deepcopy(network.state_dict()))
    bar = None
    if job.progress:
        from tqdm import tqdm

        bar = tqdm(total=epochs, unit="epoch", file=sys.stderr, dynamic_ncols=True)
    for epoch in range(1, epochs + 1):
        network.train()
        order = torch.as_tensor(rng.permutation(n_train))
        total = 0.0
        for k in range(0, n_train, job.batch_size):
            b = order[k : k + job.batch_size]
            opt.zero_grad()
            loss = step(b)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
        val_loss, val_err = validate()
        curve["train_loss"].append(total / n_train)
        curve["val_loss"].append(val_loss)
        curve["val_error_m"].append(val_err)
        if val_err < best[0]:
            best = (val_err, epoch, copy.deepcopy(network.state_dict()))
        if bar is not None:
            bar.set_postfix(val_cm=f"{val_err * 100:.2f}")
            bar.update()
        if epoch - best[1] >= job.patience:
            break
    if bar is not None:
        bar.close()
    network.load_state_dict(best[2])
    return network.eval(), curve, best[1]


def _fit_heatmap(
    job: TrainJob,
    spec: FeatureSpec,
    data: PreparedData,
    train: NDArray[np.int64],
    val: NDArray[np.int64],
    epochs: int,
    lr: float,
) -> tuple[Any, dict[str, list[float]], int]:
    """Adam on the cross-entropy of the heat map against the bilinearly spread true point."""
    import torch

    inputs = data.inputs
    assert inputs is not None
    torch.manual_seed(job.seed)
    network = build_network(spec)
    opt = torch.optim.Adam(network.parameters(), lr=lr, weight_decay=job.weight_decay)
    rel = data.Y.astype(np.float64) * spec.xy_scale_m
    T = soft_target(spec, rel)
    Itr, Ttr = torch.as_tensor(inputs[train]), torch.as_tensor(T[train])
    Iva, Tva = torch.as_tensor(inputs[val]), torch.as_tensor(T[val])
    predictor = Predictor(network, spec)
    rng = np.random.default_rng([job.seed, 0xBA7C4])

    def cross_entropy(logits: Any, target: Any) -> Any:
        return -(target * torch.log_softmax(logits, dim=1)).sum(dim=1).mean()

    def validate() -> tuple[float, float]:
        network.eval()
        with torch.no_grad():
            loss = float(cross_entropy(network(Iva), Tva))
        err = np.hypot(*(predictor.predict_heatmap(inputs[val]) - rel[val]).T).mean()
        return loss, float(err)

    def step(b: Any) -> Any:
        return cross_entropy(network(Itr[b]), Ttr[b])

    return _epochs(job, network, opt, step, validate, len(train), epochs, rng)


def _choose_radius(
    dataset: PressDataset, data: PreparedData, train: NDArray[np.int64], max_presses: int = 200
) -> tuple[float, dict[str, float]]:
    """The exclusion radius of the prior and second baseline, on (<= 200) training presses."""
    pick = train[np.linspace(0, len(train) - 1, min(max_presses, len(train))).astype(int)]
    scores: dict[str, float] = {}
    for r in EXCLUDE_RADII_M:
        pred = np.array(
            [
                highest_excluding(dataset.cloud(int(data.before_cloud[i])), data.press_xy_m[i], r)
                for i in pick
            ]
        ).reshape(-1, 2)
        scores[f"{r:.3f}"] = float(_errors(pred, data.target_xy_m[pick]).mean())
    best = min(scores, key=lambda k: scores[k])
    return float(best), scores


def loss_png(report: dict[str, Any]) -> bytes:
    """Training and validation loss, and the validation error against the baselines."""
    from pinsa.plotting import figure_png, pyplot

    plt = pyplot()

    curve = report["curve"]
    epochs = np.arange(1, len(curve["train_loss"]) + 1)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    ax0.semilogy(epochs, curve["train_loss"], label="train")
    ax0.semilogy(epochs, curve["val_loss"], label="validation")
    ax0.axvline(report["best_epoch"], color="grey", ls=":", label="kept epoch")
    ax0.set_xlabel("epoch")
    ax0.set_ylabel("loss (MSE or cross-entropy)")
    ax0.legend()
    ax0.grid(alpha=0.3)
    ax1.plot(epochs, np.asarray(curve["val_error_m"]) * 100, label="validation error")
    plain = report.get("plain_paper_network")
    if plain:
        plain_err = np.asarray(plain["val_error_m"]) * 100
        ax1.plot(
            np.arange(1, len(plain_err) + 1), plain_err, lw=0.8, label="validation, paper's MLP"
        )
    b = report["baselines"]
    for value, label, style in (
        (report["test_error_m"], "test error (kept epoch)", "-"),
        (b["highest_before_m"], "baseline: highest before", "--"),
        (b["highest_before_excluding_pressed_m"], "baseline: highest excl. pressed", "-."),
        (b.get("twin_highest_m"), "baseline: twin's highest", (0, (3, 1, 1, 1))),
        (report["paper_test_error_m"], "paper: 2.3 cm", ":"),
    ):
        if value is not None:
            ax1.axhline(
                value * 100, ls=style, lw=1, label=label, color="k" if style == "-" else None
            )
    ax1.set_xlabel("epoch")
    ax1.set_ylabel("mean Euclidean error [cm]")
    ax1.set_ylim(bottom=0)
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    fig.suptitle(
        f"one-step predictor: {report['sizes']['n_samples']} presses, seed {report['seed']}"
    )
    return figure_png(fig, dpi=100)


def load_report(path: str | Path) -> dict[str, Any]:
    """Read a MODEL.json back, checking its version.

    Raises:
        InputError: missing, not JSON, or an unknown format_version.
    """
    from pinsa.atomic import read_json_versioned

    doc: dict[str, Any] = read_json_versioned(
        path, MODEL_FORMAT_VERSION, "model report", "pinsa train DATASET --out MODEL.pt"
    )
    return doc
