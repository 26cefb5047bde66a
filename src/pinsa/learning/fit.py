"""Identify the dough model from the station's own presses, and measure its errors.

A press-effect dataset (``pinsa collect``) holds, for each press, the dough as the camera saw it
before and after and where the hand went. On the model's grid each scan becomes a height map
(``Dough.from_cloud``: the same binning and filtering the twin planners use), so a model is
judged exactly as a planner uses it:

- **one-step error**: from the map before a press, the model's map after it, against the map
  the camera saw after it;
- **k-step error**: from the map before press ``s``, the model's map after presses ``s`` ..
  ``s + k - 1`` pressed one after the other without a scan (what a multi-press plan relies
  on), against the map seen after the last.

Errors are absolute height differences over the dough's footprint (the cells where the map
before, the map after or the prediction holds dough), pooled over presses: MAE and p95, metres.
The measured map has no rim below the segmentation's ``above_plane_m`` (those points are taken
for board), so even an exact physics has an error there: that is the error a planner sees.

``fit_physical`` minimises the mean one-step MAE over the training doughs' presses by Powell's
method (scipy) in a box of normalised parameters. Why Powell: the objective is a deterministic
simulation that is continuous but not smooth in the parameters (cells enter and leave the
contact patch), 6 parameters need no population, and each evaluation costs about a second on
400 presses, so a line-search method that needs tens of evaluations per parameter fits in
minutes where CMA-ES or differential evolution need several times more.

Doughs, not presses, are split into training and held-out (``split_doughs``): presses of one
dough share its material, so a press-level split would leak it.

Whether a model's held-out error differs from another's (``compare_models``) is a paired
bootstrap of the per-press differences: both models predict the same held-out presses, so the
pairing removes what makes one press harder than another. It resamples doughs when there are
``MIN_BOOTSTRAP_DOUGHS`` or more (presses of one dough share its shape and material, so they are
not independent and resampling them alone makes the interval too narrow), presses otherwise
(and says so).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinsa.dough import Dough, DoughParams
from pinsa.dough.model import DoughModel, PhysicalModel
from pinsa.errors import InputError
from pinsa.learning.dataset import PressDataset

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class FreeParameter:
    """One value a fit adjusts: where it lives and the box it may take.

    Attributes:
        section: ``dough`` or ``hand`` (the station file's section), or ``human_like`` (the
            Human-like pressing areas, which only the paper fit adjusts).
        name: the field of that section.
        low, high: the box; the optimiser works on ``(value - low) / (high - low)`` in [0, 1].
    """

    section: str
    name: str
    low: float
    high: float

    @property
    def key(self) -> str:
        """``section.name``, as the fits report values (``dough.spring_back``)."""
        return f"{self.section}.{self.name}"

    def value(self, unit: float) -> float:
        """The value at a unit-box coordinate (clipped into the box)."""
        return self.low + float(np.clip(unit, 0.0, 1.0)) * (self.high - self.low)

    def unit(self, value: float) -> float:
        """The unit-box coordinate of a value."""
        return (value - self.low) / (self.high - self.low)


#: Every value a fit adjusts, and its box: the one table of them (``pinsa fit``, the online
#: refit and the paper fit, ``pinsa.bench.paper_fit``, which narrows some boxes and says why).
#: The dough's and hand's boxes reach well past the shipped values (spring-back 0.15, yield
#: slope 2, flow along the hand 0.95, tilt 25 degrees) and past what the named worlds draw, so a
#: station's own dough is inside them; on the shipped grid every point of every box is a valid
#: ``DoughParams`` or ``HandParams`` (``ring_width_m``'s top stays below ``flow_width_m``'s
#: bottom).
PARAMETER_BOXES: dict[str, FreeParameter] = {
    p.key: p
    for p in (
        FreeParameter("dough", "spring_back", 0.0, 0.6),
        FreeParameter("dough", "max_slope", 0.4, 4.0),
        FreeParameter("dough", "axial_flow", 0.0, 0.99),
        FreeParameter("dough", "bulge_m", 0.001, 0.03),
        FreeParameter("dough", "flow_width_m", 0.025, 0.08),
        FreeParameter("dough", "ring_width_m", 0.004, 0.024),
        FreeParameter("dough", "source_slope", 0.0, 1.0),
        FreeParameter("hand", "tilt_deg", 12.0, 40.0),
        FreeParameter("human_like", "jitter_m", 0.0, 0.04),
        FreeParameter("human_like", "lateral_fraction", 0.0, 1.0),
    )
}
#: The values ``fit_physical`` identifies.
FIT_PARAMETERS: tuple[FreeParameter, ...] = tuple(
    PARAMETER_BOXES[k]
    for k in (
        "dough.spring_back",
        "dough.max_slope",
        "dough.axial_flow",
        "dough.bulge_m",
        "dough.source_slope",
        "hand.tilt_deg",
    )
)
#: A cell holds dough in a map or a prediction above this.
FOOTPRINT_M = 0.0005
#: The paired bootstrap of ``compare_models``: resamples, two-sided level and seed (fixed, so a
#: report is reproducible: the same dataset and split give the same interval).
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_CONFIDENCE = 0.95
BOOTSTRAP_SEED = 0
#: Fewest held-out doughs to resample doughs rather than presses. 5 doughs make 126 distinct
#: resamples (multisets), 4 only 35: too few for a 2.5 % tail to be more than the extremes.
MIN_BOOTSTRAP_DOUGHS = 5
#: ``PairedComparison.verdict``: the model's error is lower, higher, not told apart from the
#: baseline's by the interval, or the same press for press.
VERDICTS = ("better", "worse", "not distinguishable", "no difference")


@dataclass(frozen=True, eq=False)
class DoughPresses:
    """One dough's scans as height maps on the model grid, and the presses between them.

    Attributes:
        dough_id: the dataset's dough id.
        maps_m: (C, ny, nx) float32 height map of each of the dough's scans.
        before: (n,) index into ``maps_m`` of the scan before each press.
        after: (n,) index of the scan after it.
        press_xy_m: (n, 2) board-frame press points.
        yaw_rad: (n,) hand yaws.
    """

    dough_id: int
    maps_m: F32
    before: IntArray
    after: IntArray
    press_xy_m: F64
    yaw_rad: F64

    @property
    def n_presses(self) -> int:
        """Presses on this dough."""
        return len(self.before)

    def head(self, n: int) -> DoughPresses:
        """The first ``n`` presses."""
        return dataclasses.replace(
            self,
            before=self.before[:n],
            after=self.after[:n],
            press_xy_m=self.press_xy_m[:n],
            yaw_rad=self.yaw_rad[:n],
        )

    def chain_starts(self, k: int) -> list[int]:
        """Presses ``s`` whose next ``k - 1`` presses follow on without another scan between."""
        ok = self.after[:-1] == self.before[1:]
        return [s for s in range(self.n_presses - k + 1) if all(ok[s : s + k - 1]) or k == 1]


def press_maps(dataset: PressDataset, params: DoughParams) -> list[DoughPresses]:
    """Every dough of ``dataset`` as height maps on ``params``' grid (see the module docstring).

    Raises:
        InputError: the dataset holds no press, or the grid cannot bin a cloud.
    """
    if dataset.n_samples == 0:
        raise InputError("the dataset holds no press: collect some with 'pinsa collect'")
    out = []
    for did in dataset.dough_ids:
        samples = np.flatnonzero(dataset.dough_id == did)
        if samples.size == 0:
            continue
        clouds = sorted(
            set(dataset.cloud_before[samples].tolist()) | set(dataset.cloud_after[samples])
        )
        local = {c: k for k, c in enumerate(clouds)}
        maps = np.stack(
            [Dough.from_cloud(dataset.cloud_points(c), params).h_m for c in clouds]
        ).astype(np.float32)
        out.append(
            DoughPresses(
                dough_id=int(did),
                maps_m=maps,
                before=np.array([local[int(c)] for c in dataset.cloud_before[samples]]),
                after=np.array([local[int(c)] for c in dataset.cloud_after[samples]]),
                press_xy_m=dataset.press_xy_m[samples].astype(np.float64),
                yaw_rad=dataset.yaw_rad[samples].astype(np.float64),
            )
        )
    return out


def split_doughs(
    doughs: Sequence[DoughPresses], heldout_fraction: float = 0.25, seed: int = 0
) -> tuple[list[DoughPresses], list[DoughPresses]]:
    """(training, held-out) doughs, drawn by dough with ``seed``; at least one of each.

    Raises:
        InputError: fewer than two doughs.
    """
    if len(doughs) < 2:
        raise InputError(
            f"the dataset holds {len(doughs)} dough(s); fitting needs at least 2 (one held out): "
            "collect more presses"
        )
    n_held = min(max(1, round(heldout_fraction * len(doughs))), len(doughs) - 1)
    order = np.random.default_rng(seed).permutation(len(doughs))
    held = set(order[:n_held].tolist())
    train = [d for k, d in enumerate(doughs) if k not in held]
    return train, [d for k, d in enumerate(doughs) if k in held]


def first_presses(doughs: Sequence[DoughPresses], n: int) -> list[DoughPresses]:
    """The first ``n`` presses of ``doughs`` in order (whole doughs, the last one cut)."""
    out, left = [], n
    for d in doughs:
        if left <= 0:
            break
        out.append(d.head(left) if d.n_presses > left else d)
        left -= min(d.n_presses, left)
    return out


def predict(model: DoughModel, d: DoughPresses, start: int, k: int = 1) -> F64:
    """The model's map after presses ``start .. start + k - 1`` from the map before ``start``.

    A press the model's grid cannot hold is skipped (the planner would rescan there).
    """
    twin = model.from_map(d.maps_m[d.before[start]].astype(np.float64))
    for s in range(start, start + k):
        try:
            twin.press((float(d.press_xy_m[s, 0]), float(d.press_xy_m[s, 1])), float(d.yaw_rad[s]))
        except InputError:
            continue
    return twin.h_m


def map_abs_errors(pred_m: F64, after_m: F64, before_m: F64) -> F64:
    """|prediction - measured| over the footprint (before, after or prediction hold dough)."""
    foot = (before_m > FOOTPRINT_M) | (after_m > FOOTPRINT_M) | (pred_m > FOOTPRINT_M)
    return np.abs(pred_m[foot] - after_m[foot])


@dataclass(frozen=True)
class MapError:
    """Map errors pooled over presses.

    Attributes:
        mae_m: mean absolute error over every footprint cell.
        p95_m: its 95th percentile.
        mean_press_mae_m: the mean of the per-press MAEs (each press weighs the same).
        n_presses: presses (or k-press chains) it was measured on.
    """

    mae_m: float
    p95_m: float
    mean_press_mae_m: float
    n_presses: int


def k_step_error(model: DoughModel, doughs: Sequence[DoughPresses], k: int = 1) -> MapError:
    """The model's k-press-ahead map error over every chain of ``k`` presses in ``doughs``.

    Raises:
        InputError: no chain of ``k`` presses.
    """
    errors, per_press = [], []
    for d in doughs:
        for s in d.chain_starts(k):
            pred = predict(model, d, s, k)
            e = map_abs_errors(
                pred,
                d.maps_m[d.after[s + k - 1]].astype(np.float64),
                d.maps_m[d.before[s]].astype(np.float64),
            )
            if e.size:
                errors.append(e)
                per_press.append(float(e.mean()))
    if not errors:
        raise InputError(f"no chain of {k} presses in the held-out doughs: collect longer doughs")
    pooled = np.concatenate(errors)
    return MapError(
        mae_m=float(pooled.mean()),
        p95_m=float(np.percentile(pooled, 95)),
        mean_press_mae_m=float(np.mean(per_press)),
        n_presses=len(per_press),
    )


def press_errors(model: DoughModel, doughs: Sequence[DoughPresses]) -> list[F64]:
    """Per dough, the one-step MAE of each press over its footprint (NaN if that is empty).

    The same presses in the same order for every model, so two models' errors pair up.
    """
    out = []
    for d in doughs:
        e = np.full(d.n_presses, np.nan)
        for s in range(d.n_presses):
            cells = map_abs_errors(
                predict(model, d, s, 1),
                d.maps_m[d.after[s]].astype(np.float64),
                d.maps_m[d.before[s]].astype(np.float64),
            )
            if cells.size:
                e[s] = cells.mean()
        out.append(e)
    return out


@dataclass(frozen=True)
class PairedComparison:
    """A model's held-out per-press error against a baseline's, with a bootstrap interval.

    Attributes:
        mean_model_m: the model's mean per-press error.
        mean_baseline_m: the baseline's, on the same presses.
        mean_difference_m: model - baseline (negative: the model's error is lower).
        interval_m: (low, high) percentile interval of that difference.
        confidence: its two-sided level.
        resamples: bootstrap resamples drawn.
        seed: their seed.
        resampled: ``"doughs"`` (all of a dough's presses drawn together) or ``"presses"``.
        n_doughs: doughs the presses are on.
        n_presses: paired presses.
        verdict: one of ``VERDICTS``.
    """

    mean_model_m: float
    mean_baseline_m: float
    mean_difference_m: float
    interval_m: tuple[float, float]
    confidence: float
    resamples: int
    seed: int
    resampled: str
    n_doughs: int
    n_presses: int
    verdict: str

    @property
    def why_resampled(self) -> str:
        """Why this unit was resampled, in words."""
        if self.resampled == "doughs":
            return (
                "doughs resampled: presses of one dough share its shape and material, "
                "so they are not independent"
            )
        return (
            f"presses resampled: {self.n_doughs} held-out dough(s), fewer than "
            f"{MIN_BOOTSTRAP_DOUGHS} to resample doughs; presses of one dough are not "
            "independent, so the interval is too narrow"
        )

    def as_json(self) -> dict[str, Any]:
        """Plain floats, ints and strings for the report."""
        return {
            "metric": "one-step map MAE per press, m (each press weighs the same)",
            "mean_model_m": self.mean_model_m,
            "mean_baseline_m": self.mean_baseline_m,
            "mean_difference_m": self.mean_difference_m,
            "interval_m": list(self.interval_m),
            "confidence": self.confidence,
            "method": "paired percentile bootstrap",
            "resamples": self.resamples,
            "seed": self.seed,
            "resampled": self.resampled,
            "why_resampled": self.why_resampled,
            "n_doughs": self.n_doughs,
            "n_presses": self.n_presses,
            "verdict": self.verdict,
        }


def paired_bootstrap(
    model_errors: Sequence[F64],
    baseline_errors: Sequence[F64],
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = BOOTSTRAP_CONFIDENCE,
    seed: int = BOOTSTRAP_SEED,
    min_doughs: int = MIN_BOOTSTRAP_DOUGHS,
) -> PairedComparison:
    """The mean per-press difference model - baseline and its paired bootstrap interval.

    Args:
        model_errors: per dough, the model's error of each press (``press_errors``).
        baseline_errors: the baseline's, on the same presses; a press either lacks (NaN) is
            left out of both.
        resamples: bootstrap resamples.
        confidence: the interval's two-sided level.
        seed: the resamples' seed (the same seed, the same interval).
        min_doughs: resample whole doughs from this many on, presses below (module docstring).

    Returns:
        The comparison. Each resample's statistic is the mean over its presses, so with doughs
        resampled a long dough weighs as its presses do, as in the observed mean.

    Raises:
        InputError: the two do not pair up, no press is left, or a setting is out of range.
    """
    if len(model_errors) != len(baseline_errors) or any(
        np.shape(a) != np.shape(b) for a, b in zip(model_errors, baseline_errors, strict=True)
    ):
        raise InputError("paired_bootstrap: the two models' errors are not on the same presses")
    if resamples < 1 or not 0.0 < confidence < 1.0:
        raise InputError("paired_bootstrap: resamples must be >= 1, confidence in (0, 1)")
    diffs, model_kept, base_kept = [], [], []
    for a, b in zip(model_errors, baseline_errors, strict=True):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.any():
            diffs.append(a[ok] - b[ok])
            model_kept.append(a[ok])
            base_kept.append(b[ok])
    if not diffs:
        raise InputError("paired_bootstrap: no press both models were measured on")
    flat = np.concatenate(diffs)
    observed = float(flat.mean())
    rng = np.random.default_rng(seed)
    if len(diffs) >= min_doughs:
        resampled = "doughs"
        sums = np.array([d.sum() for d in diffs])
        counts = np.array([d.size for d in diffs], dtype=np.float64)
        pick = rng.integers(0, len(diffs), size=(resamples, len(diffs)))
        stats = sums[pick].sum(axis=1) / counts[pick].sum(axis=1)
    else:
        resampled = "presses"
        stats = flat[rng.integers(0, flat.size, size=(resamples, flat.size))].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    low, high = (float(v) for v in np.quantile(stats, [tail, 1.0 - tail]))
    if not flat.any():
        verdict = "no difference"
    elif flat.size < 2:  # one press: the interval is that press, it tells nothing apart
        verdict = "not distinguishable"
    elif high < 0.0:
        verdict = "better"
    elif low > 0.0:
        verdict = "worse"
    else:
        verdict = "not distinguishable"
    return PairedComparison(
        mean_model_m=float(np.concatenate(model_kept).mean()),
        mean_baseline_m=float(np.concatenate(base_kept).mean()),
        mean_difference_m=observed,
        interval_m=(low, high),
        confidence=confidence,
        resamples=resamples,
        seed=seed,
        resampled=resampled,
        n_doughs=len(diffs),
        n_presses=int(flat.size),
        verdict=verdict,
    )


def compare_models(
    model: DoughModel, baseline: DoughModel, doughs: Sequence[DoughPresses], **kwargs: Any
) -> PairedComparison:
    """``paired_bootstrap`` of two models' one-step errors on ``doughs`` (held-out ones).

    Args:
        model: the model judged.
        baseline: the model it is judged against.
        doughs: the presses both predict.
        **kwargs: ``paired_bootstrap``'s settings.
    """
    return paired_bootstrap(press_errors(model, doughs), press_errors(baseline, doughs), **kwargs)


def k_step_curve(
    model: DoughModel, doughs: Sequence[DoughPresses], k_max: int = 5
) -> list[MapError | None]:
    """``k_step_error`` for k = 1 .. ``k_max`` (None where no chain is that long)."""
    out: list[MapError | None] = []
    for k in range(1, k_max + 1):
        try:
            out.append(k_step_error(model, doughs, k))
        except InputError:
            out.append(None)
    return out


def with_values(base: PhysicalModel, values: dict[str, float], label: str) -> PhysicalModel:
    """``base`` with ``values`` ({"dough.spring_back": 0.2, "hand.tilt_deg": 20, ...})."""
    dough: dict[str, Any] = {
        k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("dough.")
    }
    hand: dict[str, Any] = {
        k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("hand.")
    }
    return PhysicalModel(
        dataclasses.replace(base.dough, **dough), dataclasses.replace(base.hand, **hand), label
    )


def model_values(model: PhysicalModel) -> dict[str, float]:
    """The fitted parameters' values in ``model``."""
    return model_values_for(model, FIT_PARAMETERS)


@dataclass(frozen=True)
class FitResult:
    """What ``fit_physical`` found.

    Attributes:
        model: the fitted model.
        values: its fitted parameters.
        start_objective_m: mean per-press one-step MAE on the training presses at the start.
        objective_m: the same at the fitted values.
        evaluations: objective evaluations made.
        n_train_presses: training presses.
    """

    model: PhysicalModel
    values: dict[str, float]
    start_objective_m: float
    objective_m: float
    evaluations: int
    n_train_presses: int


def fit_physical(
    train: Sequence[DoughPresses],
    base: PhysicalModel | None = None,
    max_evaluations: int = 300,
    parameters: Sequence[FreeParameter] = FIT_PARAMETERS,
    on_evaluation: Callable[[int, float], None] | None = None,
) -> FitResult:
    """Fit the model's dough and hand values to the training presses (module docstring).

    Args:
        train: training doughs.
        base: the model whose other values are kept, and the start (default: the shipped one).
        max_evaluations: most objective evaluations.
        parameters: what to fit, as ``FIT_PARAMETERS``.
        on_evaluation: called with (evaluation number, objective) after each (progress).

    Raises:
        InputError: no training press.
    """
    from scipy.optimize import minimize

    base = base if base is not None else PhysicalModel()
    n_train = sum(d.n_presses for d in train)
    if n_train == 0:
        raise InputError("no training press to fit on")
    lo = np.array([p.low for p in parameters])
    hi = np.array([p.high for p in parameters])
    names = [p.key for p in parameters]
    start = model_values(base)
    x0 = np.clip((np.array([start[n] for n in names]) - lo) / (hi - lo), 0.0, 1.0)
    count = 0

    def values_at(x: F64) -> dict[str, float]:
        v = lo + np.clip(x, 0.0, 1.0) * (hi - lo)
        return dict(zip(names, (float(a) for a in v), strict=True))

    def objective(x: F64) -> float:
        nonlocal count
        try:
            model = with_values(base, values_at(x), "fitted")
            # the ring may not be wider than the flow: a value the model refuses costs the most
            model.dough.validate()
            model.hand.validate()
        except ValueError:
            return math.inf
        err = k_step_error(model, train, 1).mean_press_mae_m
        count += 1
        if on_evaluation is not None:
            on_evaluation(count, err)
        return err

    f0 = objective(x0)
    res = minimize(
        objective,
        x0,
        method="Powell",
        bounds=[(0.0, 1.0)] * len(names),
        options={"maxfev": max_evaluations, "xtol": 1e-3, "ftol": 1e-4},
    )
    best = values_at(np.asarray(res.x, dtype=np.float64))
    fitted = with_values(base, best, "fitted")
    f1 = float(res.fun)
    if not f1 <= f0:  # Powell never returns worse than its start, but be sure
        fitted, best, f1 = dataclasses.replace(base, label="fitted"), values_at(x0), f0
    return FitResult(fitted, best, f0, f1, count, n_train)


#: What the online refit adjusts within one episode: the values that differ most between doughs.
ONLINE_PARAMETERS: tuple[FreeParameter, ...] = tuple(
    PARAMETER_BOXES[k] for k in ("dough.spring_back", "dough.max_slope", "dough.axial_flow")
)


@dataclass(frozen=True, eq=False)
class ScanPair:
    """Two scans of one dough and the presses made between them (an episode's labelled pair).

    Attributes:
        before_m: the map the presses were planned on.
        presses: (xy, yaw) of each press, in order.
        after_m: the map of the next scan.
    """

    before_m: F64
    presses: tuple[tuple[tuple[float, float], float], ...]
    after_m: F64


def pairs_error(model: DoughModel, pairs: Sequence[ScanPair]) -> float:
    """Mean per-pair MAE of the model's map after each pair's presses, over the footprint."""
    errs = []
    for p in pairs:
        twin = model.from_map(p.before_m)
        for xy, yaw in p.presses:
            try:
                twin.press(xy, yaw)
            except InputError:
                continue
        e = map_abs_errors(twin.h_m, p.after_m, p.before_m)
        if e.size:
            errs.append(float(e.mean()))
    return float(np.mean(errs)) if errs else 0.0


def refit_online(
    model: PhysicalModel,
    pairs: Sequence[ScanPair],
    max_evaluations: int = 24,
    parameters: Sequence[FreeParameter] = ONLINE_PARAMETERS,
) -> PhysicalModel:
    """A few Powell steps on ``parameters`` from ``model``'s values, on this episode's pairs.

    Cheap by design (a planner calls it after every scan): few parameters, few evaluations,
    the pairs of one dough. Returns ``model`` itself when no evaluation improved on it.
    """
    from scipy.optimize import minimize

    if not pairs:
        return model
    lo = np.array([p.low for p in parameters])
    hi = np.array([p.high for p in parameters])
    names = [p.key for p in parameters]
    start = model_values_for(model, parameters)
    x0 = np.clip((np.array([start[n] for n in names]) - lo) / (hi - lo), 0.0, 1.0)

    def at(x: F64) -> PhysicalModel:
        v = lo + np.clip(x, 0.0, 1.0) * (hi - lo)
        return with_values(model, dict(zip(names, (float(a) for a in v), strict=True)), "online")

    def objective(x: F64) -> float:
        m = at(x)
        try:
            m.dough.validate()
        except ValueError:
            return math.inf
        return pairs_error(m, pairs)

    f0 = objective(x0)
    res = minimize(
        objective,
        x0,
        method="Powell",
        bounds=[(0.0, 1.0)] * len(names),
        options={"maxfev": max_evaluations, "xtol": 1e-2, "ftol": 1e-3},
    )
    if not float(res.fun) < f0:
        return model
    return at(np.asarray(res.x, dtype=np.float64))


def model_values_for(model: PhysicalModel, parameters: Sequence[FreeParameter]) -> dict[str, float]:
    """``parameters``' values in ``model``."""
    return {
        p.key: float(getattr(model.dough if p.section == "dough" else model.hand, p.name))
        for p in parameters
    }
