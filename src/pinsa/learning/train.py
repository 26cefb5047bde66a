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

By default the network learns a correction to the second baseline (``prior="excluding"``, see
``pinsa.learning.predictor``); the paper's plain network (``prior="none"``) is trained on the same
split too and its test error reported beside, so the benefit of the prior is measured, not
claimed. The kept epoch is the one with the lowest mean validation error (epoch 0, the untrained
correction, included), so the prior is never made worse on the validation doughs.
"""

from __future__ import annotations

import copy
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinsa.atomic import write_bytes_atomic, write_json_atomic
from pinsa.errors import InputError, PerceptionError
from pinsa.learning.dataset import PressDataset, load_dataset
from pinsa.learning.predictor import (
    MODEL_FORMAT_VERSION,
    FeatureSpec,
    Predictor,
    build_network,
    decode_output,
    encode_target,
    features,
    highest_excluding,
)
from pinsa.types import DoughState

PAPER_TEST_ERROR_M = 0.023
EXCLUDE_RADII_M = (0.005, 0.01, 0.015, 0.02, 0.03, 0.04)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class TrainJob:
    """What ``pinsa train`` does.

    Attributes:
        dataset_path: a dataset from ``pinsa collect``.
        model_path: the model file to write; ``<stem>.json`` and ``<stem>_loss.png`` go beside it.
        epochs: passes over the training presses.
        seed: seeds the split, the initial weights and the batch order.
        test_fraction: share of the doughs held out for the test.
        val_fraction: share of the doughs held out to pick the epoch.
        batch_size: presses per Adam step.
        learning_rate: Adam's step size.
        weight_decay: L2 penalty (Adam's ``weight_decay``).
        frame: ``hand`` or ``board`` (see ``pinsa.learning.predictor``).
        method: height-map method of the inputs, ``bin`` or ``delaunay``.
        hidden: hidden units (128 in the paper).
        prior: ``excluding`` (learn a correction to the second baseline) or ``none`` (the
            paper's plain regression).
        compare_plain: also train the plain network on the same split and report its error.
        threads: torch CPU threads during training.
        progress: a progress bar over epochs on stderr.
    """

    dataset_path: str | Path
    model_path: str | Path
    epochs: int = 200
    seed: int = 0
    test_fraction: float = 0.2
    val_fraction: float = 0.1
    batch_size: int = 64
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    frame: str = "hand"
    method: str = "bin"
    hidden: int = 128
    prior: str = "excluding"
    compare_plain: bool = True
    threads: int = 1
    progress: bool = False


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


def prepare(dataset: PressDataset, spec: FeatureSpec) -> PreparedData:
    """Measure every scan once and build the network's inputs and targets.

    Args:
        dataset: a loaded dataset.
        spec: the feature layout.

    Returns:
        The prepared arrays (presses whose scans cannot be measured are dropped and counted).
    """
    from pinsa.perception.measure import measure

    states: dict[int, DoughState | None] = {}

    def state(i: int) -> DoughState | None:
        if i not in states:
            try:
                states[i] = measure(dataset.cloud(i))
            except PerceptionError:
                states[i] = None
        return states[i]

    rows: list[int] = []
    X, Y, tgt, cen, yaw, hb = [], [], [], [], [], []
    for i in range(dataset.n_samples):
        b, a = state(int(dataset.cloud_before[i])), state(int(dataset.cloud_after[i]))
        if b is None or a is None:
            continue
        y = float(dataset.yaw_rad[i])
        X.append(features(spec, b.cloud.points_m, b.centroid_xy_m, y, dataset.press_xy_m[i]))
        Y.append(encode_target(spec, a.highest_xy_m, b.centroid_xy_m, y))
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
                f"  test error       {self.test_error_m * 100:.2f} cm "
                f"(paper {PAPER_TEST_ERROR_M * 100:.1f} cm)",
                f"  baselines        highest before {self.baseline_highest_m * 100:.2f} cm; "
                f"excluding the pressed region (r = {self.exclude_radius_m * 100:.0f} cm) "
                f"{self.baseline_excluding_m * 100:.2f} cm",
                *(
                    [
                        f"  paper's plain network (no prior) "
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
    if job.epochs < 1 or job.batch_size < 1 or not (job.learning_rate > 0):
        raise InputError("train: epochs, batch_size and learning_rate must be positive")
    if not (0 < job.test_fraction < 1 and 0 < job.val_fraction < 1):
        raise InputError("train: test_fraction and val_fraction must be in (0, 1)")
    spec = FeatureSpec(method=job.method, frame=job.frame, hidden=job.hidden, prior=job.prior)
    spec.validate()
    model_path = Path(job.model_path)
    json_path, png_path = side_paths(model_path)
    if model_path.is_dir():
        raise InputError(f"--out {model_path}: is a folder; give a model file such as model.pt")
    dataset = load_dataset(job.dataset_path)
    data = prepare(dataset, spec)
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
    P = _encode_all(spec, excl_xy, data) if spec.prior == "excluding" else np.zeros_like(data.Y)
    t_prepared = time.perf_counter()

    threads = torch.get_num_threads()
    torch.set_num_threads(job.threads)
    try:
        network, curve, best_epoch = _fit(job, spec, data.X, data.Y, P, train, val)
        plain: dict[str, Any] | None = None
        if job.compare_plain and spec.prior != "none":
            plain_spec = replace(spec, prior="none")
            zero = np.zeros_like(data.Y)
            net_p, curve_p, best_p = _fit(job, plain_spec, data.X, data.Y, zero, train, val)
            err_p = _errors(
                _decode_all(plain_spec, Predictor(net_p, plain_spec), data, zero, test),
                data.target_xy_m[test],
            )
            plain = {
                "test_error_m": float(err_p.mean()),
                "best_epoch": best_p,
                "val_error_m": curve_p["val_error_m"],
            }
    finally:
        torch.set_num_threads(threads)
    t_trained = time.perf_counter()
    predictor = Predictor(network, spec)

    test_err = _errors(_decode_all(spec, predictor, data, P, test), data.target_xy_m[test])
    train_err = _errors(_decode_all(spec, predictor, data, P, train), data.target_xy_m[train])
    base_high = _errors(data.highest_before_xy_m[test], data.target_xy_m[test])
    base_excl = _errors(excl_xy[test], data.target_xy_m[test])
    base_centroid = _errors(data.centroid_xy_m[test], data.target_xy_m[test])
    report: dict[str, Any] = {
        "format_version": MODEL_FORMAT_VERSION,
        "model": str(model_path),
        "dataset": str(job.dataset_path),
        "dataset_checksum_sha256": dataset.checksum(),
        "test_error_m": float(test_err.mean()),
        "test_error_median_m": float(np.median(test_err)),
        "test_error_p90_m": float(np.percentile(test_err, 90)),
        "train_error_m": float(train_err.mean()),
        "paper_test_error_m": PAPER_TEST_ERROR_M,
        "baselines": {
            "highest_before_m": float(base_high.mean()),
            "highest_before_excluding_pressed_m": float(base_excl.mean()),
            "exclude_radius_m": radius,
            "exclude_radius_train_errors_m": radius_scores,
            "centroid_before_m": float(base_centroid.mean()),
        },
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
        "epochs": job.epochs,
        "best_epoch": best_epoch,
        "settings": {
            k: v for k, v in asdict(job).items() if k not in ("dataset_path", "model_path")
        },
        "features": asdict(spec),
        "prepare_time_s": t_prepared - t_start,
        "train_time_s": t_trained - t_prepared,
        "curve": curve,
    }
    predictor.save(model_path, info={k: v for k, v in report.items() if k != "curve"})
    write_json_atomic(json_path, report)
    write_bytes_atomic(png_path, loss_png(report))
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


def _encode_all(spec: FeatureSpec, xy: F64, data: PreparedData) -> NDArray[np.float32]:
    return np.array(
        [
            encode_target(spec, xy[i], data.centroid_xy_m[i], data.yaw_rad[i])
            for i in range(len(xy))
        ],
        dtype=np.float32,
    ).reshape(-1, 2)


def _decode_all(
    spec: FeatureSpec,
    predictor: Predictor,
    data: PreparedData,
    P: NDArray[np.float32],
    idx: NDArray[np.int64],
) -> F64:
    out = predictor.predict_scaled(data.X[idx], P[idx])
    return np.array(
        [
            decode_output(spec, o, data.centroid_xy_m[i], data.yaw_rad[i])
            for o, i in zip(out, idx, strict=True)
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
    opt = torch.optim.Adam(
        network.parameters(), lr=job.learning_rate, weight_decay=job.weight_decay
    )
    loss_fn = torch.nn.MSELoss()
    Xtr, Ytr, Ptr = (torch.as_tensor(a[train]) for a in (X, Y, P))
    Xva, Yva, Pva = (torch.as_tensor(a[val]) for a in (X, Y, P))
    rng = np.random.default_rng([job.seed, 0xBA7C4])
    curve: dict[str, list[float]] = {"train_loss": [], "val_loss": [], "val_error_m": []}

    def validate() -> tuple[float, float]:
        network.eval()
        with torch.no_grad():
            out = network(Xva) + Pva
            # the frame rotation keeps lengths, so the error is the scaled distance
            err = float(torch.linalg.norm(out - Yva, dim=1).mean()) * spec.xy_scale_m
            return float(loss_fn(out, Yva)), err

    _, err0 = validate()
    best = (err0, 0, copy.deepcopy(network.state_dict()))
    bar = None
    if job.progress:
        from tqdm import tqdm

        bar = tqdm(total=job.epochs, unit="epoch", file=sys.stderr, dynamic_ncols=True)
    for epoch in range(1, job.epochs + 1):
        network.train()
        order = torch.as_tensor(rng.permutation(len(train)))
        total = 0.0
        for k in range(0, len(train), job.batch_size):
            b = order[k : k + job.batch_size]
            opt.zero_grad()
            loss = loss_fn(network(Xtr[b]) + Ptr[b], Ytr[b])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
        val_loss, val_err = validate()
        curve["train_loss"].append(total / len(train))
        curve["val_loss"].append(val_loss)
        curve["val_error_m"].append(val_err)
        if val_err < best[0]:
            best = (val_err, epoch, copy.deepcopy(network.state_dict()))
        if bar is not None:
            bar.set_postfix(val_cm=f"{val_err * 100:.2f}")
            bar.update()
    if bar is not None:
        bar.close()
    network.load_state_dict(best[2])
    return network.eval(), curve, best[1]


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
    ax0.set_ylabel("MSE (scaled units)")
    ax0.legend()
    ax0.grid(alpha=0.3)
    ax1.plot(epochs, np.asarray(curve["val_error_m"]) * 100, label="validation error")
    plain = report.get("plain_paper_network")
    if plain:
        ax1.plot(
            epochs, np.asarray(plain["val_error_m"]) * 100, lw=0.8, label="validation, no prior"
        )
    b = report["baselines"]
    for value, label, style in (
        (report["test_error_m"], "test error (kept epoch)", "-"),
        (b["highest_before_m"], "baseline: highest before", "--"),
        (b["highest_before_excluding_pressed_m"], "baseline: highest excl. pressed", "-."),
        (report["paper_test_error_m"], "paper: 2.3 cm", ":"),
    ):
        ax1.axhline(value * 100, ls=style, lw=1, label=label, color="k" if style == "-" else None)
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
