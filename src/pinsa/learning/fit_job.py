"""``pinsa fit``: identify the dough model from a press dataset and report its held-out errors.

::

    DATA.h5 --press_maps--> doughs --split_doughs(--split-seed)--> train | held-out
    physical: fit_physical(train) -> OUT (dough_model.toml)
    learned:  fit_physical(train) (or --base), then train_learned(train, that) -> OUT (.pt)
    OUT.json: n_train_presses, heldout_after_map_mae_m, k_step_mae_m {default, fitted[, learned]},
              heldout_comparison (paired bootstrap against default), warnings

The *default* model is the physics with the ``[dough]`` and ``[hand]`` the dataset was collected
with (what the twin planners would press without a fit); every error is measured on held-out
doughs only (``pinsa.learning.fit``). Whether a model beats the default is said only where the
paired bootstrap interval of the difference excludes zero (``pinsa.learning.fit.paired_bootstrap``);
a training set below ``MIN_TRAIN_PRESSES`` presses or ``MIN_TRAIN_DOUGHS`` doughs is warned about
on stderr and in the report. The model and its report land together or not at all.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinsa import __version__
from pinsa.config import from_table, split_legacy_dough
from pinsa.dough import DoughParams, HandParams
from pinsa.dough.model import DoughModel, PhysicalModel
from pinsa.errors import ConfigError, InputError
from pinsa.learning.dataset import PressDataset, load_dataset
from pinsa.learning.fit import (
    DoughPresses,
    FitResult,
    MapError,
    PairedComparison,
    first_presses,
    fit_physical,
    k_step_curve,
    model_values,
    paired_bootstrap,
    press_errors,
    press_maps,
    split_doughs,
)
from pinsa.learning.model_file import load_physical_model, physical_model_toml

KINDS = ("physical", "learned")
#: the training sizes of the learning curve (presses); "all" is added
CURVE_PRESSES = (25, 100, 400)
#: Below either, ``pinsa fit`` warns that its values are not settled. Measured with
#: ``benchmarks/fit_minimum.py`` on the simulated station (800 presses, a third of the doughs
#: held out): fits on up to 4 disjoint sets of d doughs x their first p presses, "settled" when
#: every set's spring_back, max_slope and axial_flow lie within a fifth of how far the fit on
#: the whole pool (16 doughs, 555 presses) moved each from the shipped value. In the default
#: world (the truth is the shipped values, but what the camera and segmentation do to the maps
#: moves the fit to spring_back 0.20, max_slope 1.5 on any amount of data; on the exact maps of
#: the model backend 10 presses give 0.150-0.157) 4 doughs pressed to their end (107-160 presses)
#: settle; 1 or 2 doughs at any length, or 4 cut to 10-20 presses each (40-80 presses), do not
#: (a dough's late presses on flatter dough pin max_slope). In ``--world varied`` (each dough
#: its own material) it takes 8 doughs (243-309 presses): the minimum is a floor.
MIN_TRAIN_PRESSES = 100
MIN_TRAIN_DOUGHS = 4


@dataclass(frozen=True)
class FitJob:
    """What ``pinsa fit`` does.

    Attributes:
        dataset_path: a press dataset (``pinsa collect``).
        out_path: the model file: ``.toml`` for ``physical``, ``.pt`` for ``learned``; the
            report goes to ``OUT.json``.
        kind: ``physical`` (identify the physics' values) or ``learned`` (a network's correction
            over the fitted physics, or over ``base_path``).
        split_seed: draws the held-out doughs.
        heldout_fraction: share of the doughs held out.
        max_evaluations: most objective evaluations of the physical fit.
        k_max: the k-press-ahead errors reported, k = 1 .. k_max.
        learning_curve: also fit on the first 25, 100, 400 training presses and report each.
        base_path: for ``learned``: the physical model to correct (None: fit one first).
        learned_path: for ``physical``: also report this learned model's errors.
        seed: the learned model's training seed.
        force: replace a file at ``out_path`` (or its ``.json``) of another kind
            (``pinsa.outputs``); the dataset and the models read are never replaced.
        progress: a progress line on stderr.
    """

    dataset_path: str | Path
    out_path: str | Path
    kind: str = "physical"
    split_seed: int = 0
    heldout_fraction: float = 0.25
    max_evaluations: int = 200
    k_max: int = 5
    learning_curve: bool = False
    base_path: str | Path | None = None
    learned_path: str | Path | None = None
    seed: int = 0
    force: bool = False
    progress: bool = False

    def validate(self) -> None:
        """Check the settings before any work.

        Raises:
            InputError: naming the flag and what it takes.
        """
        if self.kind not in KINDS:
            raise InputError(f"--kind {self.kind!r}: known kinds are {', '.join(KINDS)}")
        suffix = Path(self.out_path).suffix.lower()
        if self.kind == "physical" and suffix != ".toml":
            raise InputError(f"--out {self.out_path}: a physical model is a .toml file")
        if self.kind == "learned" and suffix in ("", ".toml", ".json"):
            raise InputError(f"--out {self.out_path}: a learned model is a .pt file")
        if not 0.05 <= self.heldout_fraction <= 0.5:
            raise InputError("--heldout-fraction must be in [0.05, 0.5]")
        if not 1 <= self.k_max <= 10:
            raise InputError("--k-max must be in [1, 10]")
        if self.max_evaluations < 1:
            raise InputError("--max-evaluations must be >= 1")
        if self.base_path is not None and self.kind != "learned":
            raise InputError("--base is the physical model a learned one corrects: --kind learned")
        if self.learned_path is not None and self.kind != "physical":
            raise InputError("--learned adds a learned model's errors to a physical fit's report")


@dataclass(frozen=True, eq=False)
class FitReport:
    """What ``run_fit`` measured and wrote."""

    job: FitJob
    report: dict[str, Any]
    out_path: Path
    wall_s: float
    notes: tuple[str, ...] = field(default=())
    warnings: tuple[str, ...] = field(default=())

    def summary(self) -> str:
        """The lines ``pinsa fit`` prints."""
        r = self.report
        mae = r["heldout_after_map_mae_m"]
        ks = r["k_step_mae_m"]
        lines = [
            f"pinsa fit: {r['kind']} model from {r['n_train_presses']} presses on "
            f"{len(r['train_doughs'])} doughs; held out {r['n_heldout_presses']} presses on "
            f"{len(r['heldout_doughs'])} doughs",
            "  held-out after-map MAE, mm (k = 1 .. "
            f"{len(ks['default'])} presses ahead without a scan):",
        ]
        for name in ks:
            ahead = " ".join("-" if v is None else f"{v * 1000:.2f}" for v in ks[name])
            lines.append(f"    {name:<8} {mae[name] * 1000:.2f}   k-step: {ahead}")
        if r.get("fitted_values"):
            vals = ", ".join(f"{k} {v:.4g}" for k, v in r["fitted_values"].items())
            lines.append(f"  fitted         {vals}")
        for row in r.get("learning_curve", []):
            lines.append(
                f"  curve          {row['n_train_presses']:>5} presses: one-step "
                f"{row['heldout_after_map_mae_m'] * 1000:.2f} mm, 3-step "
                f"{_mm(row['k3_mae_m'])} mm"
            )
        lines += [_comparison_line(c) for c in r.get("heldout_comparison", [])]
        lines += [f"  note           {n}" for n in self.notes]
        out = self.out_path
        lines.append(f"  wrote          {out}, {out}.json ({self.wall_s:.0f} s)")
        return "\n".join(lines)


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{v * 1000:.2f}"


#: How the summary says each ``PairedComparison.verdict``: "better" only where the interval
#: excludes zero.
_VERDICT_WORDS = {
    "better": "significantly better",
    "worse": "significantly worse",
    "not distinguishable": "not distinguishable (the interval includes 0)",
    "no difference": "no difference (the same error on every press)",
}


def _plural(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _comparison_line(c: dict[str, Any]) -> str:
    lo, hi = (v * 1000 for v in c["interval_m"])
    head = (
        f"  {c['model']} vs {c['baseline']}: {c['mean_difference_m'] * 1000:+.3f} mm per press, "
        f"{c['confidence']:.0%} interval [{lo:+.3f}, {hi:+.3f}]"
    )
    if c["resampled"] == "doughs" or c["verdict"] == "no difference":
        over = f" over the {c['n_doughs']} held-out doughs" if c["resampled"] == "doughs" else ""
        return f"{head}{over}: {_VERDICT_WORDS[c['verdict']]}"
    # said where it is read: an interval over one dough's presses ignores how doughs differ
    verdict = {"better": "better", "worse": "worse"}.get(c["verdict"], _VERDICT_WORDS[c["verdict"]])
    doughs = _plural(c["n_doughs"], "held-out dough", "held-out doughs")
    return (
        f"{head}: {verdict} on these {c['n_presses']} presses, but they are of {doughs}, too "
        "few to resample doughs, so the interval is too narrow"
    )


def data_warning(n_presses: int, n_doughs: int) -> str | None:
    """The one-line warning for a training set below the minimum (None when it is not).

    Args:
        n_presses: training presses.
        n_doughs: distinct training doughs (one dough cannot tell its own shape and material
            from the station's).
    """
    if n_presses >= MIN_TRAIN_PRESSES and n_doughs >= MIN_TRAIN_DOUGHS:
        return None
    return (
        f"pinsa fit: warning: {_plural(n_presses, 'training press', 'training presses')} on "
        f"{_plural(n_doughs, 'dough', 'doughs')}, below the {MIN_TRAIN_PRESSES} presses on "
        f"{MIN_TRAIN_DOUGHS} doughs a fit needs to settle (fits on fewer doughs of one simulated "
        "station scatter by more than a fifth of how far they move the values): do not trust "
        "this model yet; collect more doughs (the collect command that made the dataset, with "
        "--resume and a larger --presses) and fit again"
    )


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def dataset_model(dataset: PressDataset, where: str) -> PhysicalModel:
    """The physics with the ``[dough]`` and ``[hand]`` the dataset was collected with.

    Raises:
        InputError: the dataset's station record cannot be read.
    """
    try:
        station = json.loads(dataset.meta.station_json)
        dough_t, hand_t = split_legacy_dough(dict(station["dough"]))
        hand_t = {**station.get("hand", {}), **hand_t}
        dough = from_table(DoughParams, dough_t, f"{where} station [dough]")
        hand = from_table(HandParams, hand_t, f"{where} station [hand]")
    except (ValueError, KeyError, TypeError, AttributeError, ConfigError) as exc:
        raise InputError(f"{where}: cannot read the station it was collected on ({exc})") from None
    return PhysicalModel(dough, hand, "default")


def _curve(model: DoughModel, held: list[DoughPresses], k_max: int) -> list[MapError | None]:
    return k_step_curve(model, held, k_max)


def _world_of(dataset: PressDataset) -> Any:
    try:
        return json.loads(dataset.meta.station_json).get("world")
    except ValueError:
        return None


def run_fit(
    job: FitJob,
    say: Callable[[str], None] | None = None,
    warn: Callable[[str], None] | None = _to_stderr,
) -> FitReport:
    """Fit (and measure) a dough model; write OUT and OUT.json together.

    Args:
        job: what to do.
        say: progress lines (None: silent).
        warn: warnings, before the work (default: stderr, ``--quiet`` or not; None: only in
            the report and ``FitReport.warnings``).

    Raises:
        InputError: bad settings, an unreadable dataset, too few doughs, an output that
            cannot be written (checked before the work), a full disk.
    """
    from pinsa.atomic import check_output_path, json_bytes, write_files_atomic

    job.validate()
    t0 = time.perf_counter()
    out = Path(job.out_path)
    # never over the dataset being fitted, a model it reads, or a file of another kind
    from pinsa.outputs import DOUGH_MODEL, FIT_REPORT, MODEL_PT

    inputs = [("", job.dataset_path), ("--base", job.base_path), ("--learned", job.learned_path)]
    for path, kind in (
        (out, DOUGH_MODEL if job.kind == "physical" else MODEL_PT),
        (out.with_name(out.name + ".json"), FIT_REPORT),
    ):
        check_output_path(
            path,
            example="dough_model.toml" if job.kind == "physical" else "model.pt",
            kind=kind,
            inputs=inputs,
            force=job.force,
        )
    where = str(job.dataset_path)
    dataset = load_dataset(job.dataset_path)
    default = dataset_model(dataset, where)
    doughs = press_maps(dataset, default.dough)
    train, held = split_doughs(doughs, job.heldout_fraction, job.split_seed)
    notes: list[str] = []
    warnings = [w for w in [data_warning(sum(d.n_presses for d in train), len(train))] if w]
    if warn is not None:
        for w in warnings:
            warn(w)
    if sum(d.n_presses for d in held) < 2 * job.k_max:
        notes.append(
            f"only {sum(d.n_presses for d in held)} held-out presses: the errors are rough"
        )

    def progress(i: int, err: float) -> None:
        if say is not None and (i == 1 or i % 10 == 0):
            say(f"pinsa fit: evaluation {i}: training one-step MAE {err * 1000:.3f} mm")

    base: PhysicalModel
    fit: FitResult | None = None
    if job.kind == "learned" and job.base_path is not None:
        base = load_physical_model(job.base_path)
    else:
        fit = fit_physical(train, default, job.max_evaluations, on_evaluation=progress)
        base = fit.model
    models: dict[str, DoughModel] = {"default": default, "fitted": base}
    learned = None
    if job.kind == "learned":
        from pinsa.learning.dynamics import train_learned

        if say is not None:
            say("pinsa fit: training the learned correction over the fitted physics")
        learned = train_learned(train, base, seed=job.seed)
        models["learned"] = learned
    elif job.learned_path is not None:
        from pinsa.learning.dynamics import LearnedModel

        models["learned"] = LearnedModel.load(job.learned_path)

    curves = {name: _curve(m, held, job.k_max) for name, m in models.items()}
    report: dict[str, Any] = {
        "kind": job.kind,
        "pinsa_version": __version__,
        "dataset": str(job.dataset_path),
        "dataset_world": _world_of(dataset),
        "split_seed": job.split_seed,
        "train_doughs": [d.dough_id for d in train],
        "heldout_doughs": [d.dough_id for d in held],
        "n_train_presses": sum(d.n_presses for d in train),
        "n_heldout_presses": sum(d.n_presses for d in held),
        "heldout_after_map_mae_m": {n: _first(c).mae_m for n, c in curves.items()},
        "heldout_after_map_p95_m": {n: _first(c).p95_m for n, c in curves.items()},
        "k_step_mae_m": {n: [None if e is None else e.mae_m for e in c] for n, c in curves.items()},
        "k_step_p95_m": {n: [None if e is None else e.p95_m for e in c] for n, c in curves.items()},
        "default_values": model_values(default),
        "fitted_values": model_values(base),
        "heldout_comparison": _comparisons(models, held),
        "training_minimum": {"presses": MIN_TRAIN_PRESSES, "doughs": MIN_TRAIN_DOUGHS},
        "warnings": warnings,
    }
    if fit is not None:
        report["fit"] = {
            "optimizer": "scipy.optimize.minimize(method='Powell'), normalised box",
            "evaluations": fit.evaluations,
            "train_objective_m": {"start": fit.start_objective_m, "end": fit.objective_m},
        }
    if job.learning_curve:
        report["learning_curve"] = learning_curve(train, held, default, job.max_evaluations)
    files: dict[str | Path, bytes] = {out: _model_bytes(job, base, learned, report)}
    files[out.with_name(out.name + ".json")] = json_bytes(report)
    write_files_atomic(files)
    return FitReport(job, report, out, time.perf_counter() - t0, tuple(notes), tuple(warnings))


def _comparisons(models: dict[str, DoughModel], held: list[DoughPresses]) -> list[dict[str, Any]]:
    """Each model against the default, and a learned one against the physics it corrects."""
    pairs = [(name, "default") for name in models if name != "default"]
    if "learned" in models and "fitted" in models:
        pairs.append(("learned", "fitted"))
    errors = {name: press_errors(m, held) for name, m in models.items()}
    out = []
    for name, baseline in pairs:
        c: PairedComparison = paired_bootstrap(errors[name], errors[baseline])
        out.append({"model": name, "baseline": baseline, **c.as_json()})
    return out


def _first(curve: list[MapError | None]) -> MapError:
    first = curve[0]
    if first is None:  # k = 1 always has a chain when there is a press
        raise InputError("no held-out press to measure on")
    return first


def _model_bytes(job: FitJob, base: PhysicalModel, learned: Any, report: dict[str, Any]) -> bytes:
    info = {
        "dataset": report["dataset"],
        "n_train_presses": report["n_train_presses"],
        "split_seed": job.split_seed,
        "pinsa_version": __version__,
    }
    if learned is not None:
        data: bytes = learned.to_bytes(info)
        return data
    return physical_model_toml(base, {"label": "fitted", **info}).encode()


def learning_curve(
    train: list[DoughPresses],
    held: list[DoughPresses],
    default: PhysicalModel,
    max_evaluations: int,
    sizes: tuple[int, ...] = CURVE_PRESSES,
) -> list[dict[str, Any]]:
    """Fit on the first ``n`` training presses for each size (and all of them); held-out errors.

    Returns:
        One row per size: n_train_presses, heldout_after_map_mae_m, k3_mae_m (None if no
        held-out chain of 3), fitted values.
    """
    total = sum(d.n_presses for d in train)
    rows = []
    for n in [s for s in sizes if s < total] + [total]:
        fit = fit_physical(first_presses(train, n), default, max_evaluations)
        curve = k_step_curve(fit.model, held, 3)
        rows.append(
            {
                "n_train_presses": n,
                "heldout_after_map_mae_m": _first(curve).mae_m,
                "k3_mae_m": None if curve[2] is None else curve[2].mae_m,
                "values": fit.values,
            }
        )
    return rows
