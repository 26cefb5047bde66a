"""The paper's press-effect analysis (section 4, Fig. 3): affected area and height drop vs z_init.

For every press, both clouds are interpolated on the 1 mm grid of a 32.5 cm square centred on the
press point (Delaunay) and binned into 65 x 65 squares of 5 mm, giving ``Z_b`` and ``Z_a``. Then::

    Z_delta = Z_a - Z_b
    C       = (Z_delta <= -1.5 mm) & (Z_a >= 0.5 mm) & (Z_b >= 0.5 mm)
    A_press = 25 mm^2 * N_Z                      (N_Z = squares where C holds)
    |dz_avg| = |mean of Z_delta over C|
    z_init  = Z_b at the square of the press point (the centre square)

and Pearson's r of A_press and |dz_avg| against z_init over the dataset (paper: 0.73 and 0.58).
The same runs through the fast direct-binning height map, and the two are compared.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.atomic import check_output_path, json_bytes, write_files_atomic
from pinsa.errors import InputError
from pinsa.learning.dataset import KINDS, PressDataset, load_dataset
from pinsa.outputs import ANALYSIS, PNG

ANALYSIS_FORMAT_VERSION = 1
GRID_CELLS = 65
GRID_CELL_M = 0.005  # 65 x 5 mm = 32.5 cm
MIN_DROP_M = 0.0015  # the smallest visible effect (camera noise), paper 4 condition (a)
MIN_HEIGHT_M = 0.0005  # "material there", conditions (b) and (c)
PAPER_R_AREA = 0.73
PAPER_R_DEPTH = 0.58
#: A low estimate of what ``--out`` receives (press_effect.png is ~100 KiB), checked first.
MIN_OUTPUT_BYTES = 64 * 1024
METHODS = ("delaunay", "bin")

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class PressEffect:
    """What one press did, from the two binned height maps.

    Attributes:
        area_m2: A_press = square area x N_Z.
        mean_drop_m: |dz_avg|, the mean height decrease over the affected squares (0 when none).
        z_init_m: Z_b at the press point's square.
        n_squares: N_Z, the squares where the mask C holds.
    """

    area_m2: float
    mean_drop_m: float
    z_init_m: float
    n_squares: int


def effect_mask(
    Z_b: ArrayLike,
    Z_a: ArrayLike,
    min_drop_m: float = MIN_DROP_M,
    min_height_m: float = MIN_HEIGHT_M,
) -> NDArray[np.bool_]:
    """The paper's mask C: a visible drop where there was dough both before and after.

    Args:
        Z_b: height map before the press, metres (0 where no dough).
        Z_a: height map after the press, same grid.
        min_drop_m: condition (a), ``Z_a - Z_b <= -min_drop_m``.
        min_height_m: conditions (b) and (c), ``Z_a >= min_height_m`` and ``Z_b >= min_height_m``:
            a change where either map is empty is mass moving sideways, not pressing.

    Returns:
        Boolean array of the maps' shape.
    """
    Z_b = np.asarray(Z_b, dtype=float)
    Z_a = np.asarray(Z_a, dtype=float)
    if Z_b.shape != Z_a.shape or Z_b.ndim != 2:
        raise InputError(f"effect_mask: Z_b {Z_b.shape} and Z_a {Z_a.shape} must be equal 2-D")
    return ((Z_a - Z_b) <= -min_drop_m) & (Z_a >= min_height_m) & (Z_b >= min_height_m)


def press_effect(
    Z_b: ArrayLike,
    Z_a: ArrayLike,
    cell_m: float = GRID_CELL_M,
    min_drop_m: float = MIN_DROP_M,
    min_height_m: float = MIN_HEIGHT_M,
) -> PressEffect:
    """A_press, |dz_avg| and z_init of one press (paper eqs. 2-3).

    Args:
        Z_b: (n, n) height map before the press, centred on the press point, n odd.
        Z_a: the same after the press.
        cell_m: side of one square (5 mm in the paper, so A_square = 25 mm^2).
        min_drop_m: see ``effect_mask``.
        min_height_m: see ``effect_mask``.

    Returns:
        The press effect.

    Example:
        >>> Zb = np.full((3, 3), 0.010); Za = Zb.copy(); Za[1, 1:] = 0.006
        >>> e = press_effect(Zb, Za)
        >>> e.n_squares, round(e.area_m2 * 1e6), round(e.mean_drop_m * 1e3, 3), e.z_init_m
        (2, 50, 4.0, 0.01)
    """
    Z_b = np.asarray(Z_b, dtype=float)
    Z_a = np.asarray(Z_a, dtype=float)
    mask = effect_mask(Z_b, Z_a, min_drop_m, min_height_m)
    if Z_b.shape[0] != Z_b.shape[1] or Z_b.shape[0] % 2 == 0:
        raise InputError(f"press_effect: maps must be square with an odd side, got {Z_b.shape}")
    n = int(mask.sum())
    drop = abs(float((Z_a - Z_b)[mask].mean())) if n else 0.0
    c = Z_b.shape[0] // 2
    return PressEffect(
        area_m2=cell_m * cell_m * n,
        mean_drop_m=drop,
        z_init_m=float(Z_b[c, c]),
        n_squares=n,
    )


@dataclass(frozen=True)
class Fit:
    """Pearson r and the least-squares line ``y = slope * x + intercept``."""

    r: float
    slope: float
    intercept: float


def pearson_fit(x: ArrayLike, y: ArrayLike) -> Fit:
    """Pearson's r and the fitted line; NaN where a variable is constant or fewer than 3 points.

    Example:
        >>> f = pearson_fit([0.0, 1.0, 2.0, 3.0], [1.0, 3.0, 5.0, 7.0])
        >>> round(f.r, 6), round(f.slope, 6), round(f.intercept, 6)
        (1.0, 2.0, 1.0)
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if len(x) < 3:
        return Fit(math.nan, math.nan, math.nan)
    dx, dy = x - x.mean(), y - y.mean()
    sxx, syy, sxy = float(dx @ dx), float(dy @ dy), float(dx @ dy)
    if sxx <= 0.0:
        return Fit(math.nan, math.nan, math.nan)
    slope = sxy / sxx
    r = sxy / math.sqrt(sxx * syy) if syy > 0.0 else math.nan
    return Fit(r, slope, float(y.mean() - slope * x.mean()))


@dataclass(frozen=True, eq=False)
class PathResult:
    """The analysis through one height-map method.

    Attributes:
        method: ``delaunay`` (the paper's) or ``bin`` (fast).
        effects: one per sample.
        area: fit of A_press [m^2] against z_init [m].
        depth: fit of |dz_avg| [m] against z_init [m].
        seconds_per_sample: CPU time (``time.process_time``) to build both maps and the effect,
            per sample, whatever the number of worker processes.
    """

    method: str
    effects: tuple[PressEffect, ...]
    area: Fit
    depth: Fit
    seconds_per_sample: float

    def columns(self) -> tuple[F64, F64, F64]:
        """(z_init_m, area_m2, mean_drop_m) as arrays."""
        z = np.array([e.z_init_m for e in self.effects])
        a = np.array([e.area_m2 for e in self.effects])
        d = np.array([e.mean_drop_m for e in self.effects])
        return z, a, d


def sample_effect(dataset: PressDataset, i: int, method: str = "delaunay") -> PressEffect:
    """The press effect of sample ``i``: both clouds mapped on the grid centred on the press."""
    from pinsa.perception.heightmap import height_map

    centre = (float(dataset.press_xy_m[i, 0]), float(dataset.press_xy_m[i, 1]))
    maps = []
    for c in (dataset.cloud_before[i], dataset.cloud_after[i]):
        pts = dataset.cloud_points(int(c)).astype(np.float64)
        if method == "delaunay":
            maps.append(height_map(pts, centre, GRID_CELLS, GRID_CELL_M, method="delaunay"))
        else:
            maps.append(height_map(pts, centre, GRID_CELLS, GRID_CELL_M, method="bin"))
    Z_b, Z_a = maps
    return press_effect(Z_b, Z_a)


def _path_result(method: str, effects: list[PressEffect], seconds_per_sample: float) -> PathResult:
    z = np.array([e.z_init_m for e in effects])
    return PathResult(
        method=method,
        effects=tuple(effects),
        area=pearson_fit(z, [e.area_m2 for e in effects]),
        depth=pearson_fit(z, [e.mean_drop_m for e in effects]),
        seconds_per_sample=seconds_per_sample,
    )


def analyze_dataset(
    dataset: PressDataset, method: str = "delaunay", indices: ArrayLike | None = None
) -> PathResult:
    """Run the press-effect analysis over a dataset's samples with one height-map method.

    Args:
        dataset: a loaded press dataset.
        method: ``delaunay`` (paper: 1 mm Delaunay grid binned to 5 mm) or ``bin`` (fast).
        indices: which samples (default all).

    Returns:
        Per-sample effects and the two fits.
    """
    if method not in METHODS:
        raise InputError(f"analysis: unknown method {method!r}; known: {', '.join(METHODS)}")
    idx = np.arange(dataset.n_samples) if indices is None else np.asarray(indices, dtype=int)
    t0 = time.process_time()
    effects = [sample_effect(dataset, int(i), method) for i in idx]
    return _path_result(method, effects, (time.process_time() - t0) / max(len(idx), 1))


_WORKER_DATASET: dict[str, PressDataset] = {}
_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _effects_chunk(args: tuple[str, str, list[int]]) -> tuple[list[PressEffect], float]:
    """Worker: effects of a block of samples and the CPU seconds they took."""
    path, method, idx = args
    if path not in _WORKER_DATASET:
        _WORKER_DATASET.clear()
        _WORKER_DATASET[path] = load_dataset(path)
    ds = _WORKER_DATASET[path]
    t0 = time.process_time()
    effects = [sample_effect(ds, i, method) for i in idx]
    return effects, time.process_time() - t0


def _analyze_parallel(
    path: Path, dataset: PressDataset, n: int, methods: tuple[str, ...], workers: int, bar: Any
) -> dict[str, PathResult]:
    """Both paths over the first ``n`` samples, in ``workers`` processes (0: in this one).

    The result does not depend on ``workers``: every sample is a pure function of its clouds.
    Even one worker is a fresh process: there BLAS runs one thread, set before it loads; in a
    process that loaded it with free threads, the Delaunay maps took ~10x longer (measured),
    its idle threads spinning on the other core.
    """
    chunk = 20
    jobs = [
        (str(path), m, list(range(k, min(k + chunk, n))))
        for m in methods
        for k in range(0, n, chunk)
    ]
    effects: dict[str, list[PressEffect]] = {m: [] for m in methods}
    cpu: dict[str, float] = dict.fromkeys(methods, 0.0)

    def take(job: tuple[str, str, list[int]], out: tuple[list[PressEffect], float]) -> None:
        effects[job[1]] += out[0]
        cpu[job[1]] += out[1]
        if bar is not None:
            bar.update(len(job[2]))

    if workers <= 0:
        _WORKER_DATASET.clear()
        _WORKER_DATASET[str(path)] = dataset
        try:
            for job in jobs:
                take(job, _effects_chunk(job))
        finally:
            _WORKER_DATASET.clear()
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the parent may hold threads (BLAS, HDF5) that a fork would copy.
        # One BLAS thread per worker: idle BLAS threads spin and steal the other workers' cores.
        ctx = multiprocessing.get_context("spawn")
        saved = {k: os.environ.get(k) for k in _THREAD_VARS}
        os.environ.update(dict.fromkeys(_THREAD_VARS, "1"))
        try:
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                for job, out in zip(jobs, pool.map(_effects_chunk, jobs), strict=True):
                    take(job, out)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    return {m: _path_result(m, effects[m], cpu[m] / max(n, 1)) for m in methods}


@dataclass(frozen=True)
class AnalyzeJob:
    """What ``pinsa analyze`` does.

    Attributes:
        dataset_path: a dataset from ``pinsa collect``.
        out_dir: where press_effect.json and press_effect.png go.
        fast_path: also run the fast binning height map and report the difference.
        max_samples: analyse only the first N samples (None: all).
        workers: processes for the height maps (None: the machine's cores, at most 8; 0: this
            process); the result is the same for any number.
        progress: a progress bar on stderr (None: when stderr is a terminal).
        force: replace files in ``out_dir`` that are not of their kind (``pinsa.outputs``).
    """

    dataset_path: str | Path
    out_dir: str | Path
    fast_path: bool = True
    max_samples: int | None = None
    workers: int | None = None
    progress: bool | None = None
    force: bool = False


@dataclass(frozen=True, eq=False)
class AnalyzeResult:
    """The analysis of a dataset and where it was written."""

    n_samples: int
    paper: PathResult
    fast: PathResult | None
    kinds: tuple[str, ...]
    json_path: Path
    png_path: Path
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def r_area(self) -> float:
        """Pearson r of A_press vs z_init (paper path)."""
        return self.paper.area.r

    @property
    def r_depth(self) -> float:
        """Pearson r of |dz_avg| vs z_init (paper path)."""
        return self.paper.depth.r

    def summary(self) -> str:
        """The human-readable summary printed by the CLI."""
        p = self.paper
        lines = [
            f"pinsa analyze: {self.n_samples} presses",
            f"  r_area   {p.area.r:+.3f}  (paper {PAPER_R_AREA:.2f}), slope "
            f"{p.area.slope * 1e4 / 1e2:.2f} cm^2/cm",
            f"  r_depth  {p.depth.r:+.3f}  (paper {PAPER_R_DEPTH:.2f}), slope "
            f"{p.depth.slope:.3f} mm/mm",
            f"  Delaunay {p.seconds_per_sample * 1e3:.1f} ms/sample",
        ]
        hk = self.extra.get("delaunay", {}).get("by_kind", {}).get("highest", {})
        if hk.get("n"):
            lines.append(
                f"  highest-point presses only ({hk['n']}): r_area {_fmt(hk['r_area'])}, "
                f"r_depth {_fmt(hk['r_depth'])}"
            )
        if self.fast is not None:
            f = self.fast
            lines.append(
                f"  fast bin r_area {f.area.r:+.3f}, r_depth {f.depth.r:+.3f} "
                f"(diff {f.area.r - p.area.r:+.3f}, {f.depth.r - p.depth.r:+.3f}); "
                f"{f.seconds_per_sample * 1e3:.2f} ms/sample"
            )
        lines.append(f"  wrote    {self.json_path}, {self.png_path}")
        return "\n".join(lines)


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:+.3f}"


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _fit_dict(fit: Fit, unit: str) -> dict[str, Any]:
    return {
        "r": _finite(fit.r),
        "slope": _finite(fit.slope),
        "intercept": _finite(fit.intercept),
        "units": unit,
    }


def _path_dict(res: PathResult, kinds: tuple[str, ...]) -> dict[str, Any]:
    z, a, d = res.columns()
    kind_arr = np.array(kinds)
    by_kind = {}
    for k in KINDS:
        sel = kind_arr == k
        # each press kind alone: the mix widens the z_init range, which by itself raises r
        fa, fd = pearson_fit(z[sel], a[sel]), pearson_fit(z[sel], d[sel])
        by_kind[k] = {"n": int(sel.sum()), "r_area": _finite(fa.r), "r_depth": _finite(fd.r)}
    return {
        "by_kind": by_kind,
        "method": res.method,
        "r_area": _finite(res.area.r),
        "r_depth": _finite(res.depth.r),
        "area_fit": _fit_dict(res.area, "A_press m^2 = slope * z_init m + intercept"),
        "depth_fit": _fit_dict(res.depth, "|dz_avg| m = slope * z_init m + intercept"),
        "seconds_per_sample": res.seconds_per_sample,
        "mean_area_m2": float(a.mean()) if len(a) else None,
        "mean_drop_m": float(d.mean()) if len(d) else None,
        "mean_z_init_m": float(z.mean()) if len(z) else None,
        "presses_with_no_visible_effect": int(sum(e.n_squares == 0 for e in res.effects)),
    }


def _comparison(paper: PathResult, fast: PathResult) -> dict[str, Any]:
    zp, ap, dp = paper.columns()
    zf, af, df = fast.columns()
    return {
        "r_area_diff": _finite(fast.area.r - paper.area.r),
        "r_depth_diff": _finite(fast.depth.r - paper.depth.r),
        "z_init_mean_abs_diff_m": float(np.mean(np.abs(zf - zp))) if len(zp) else None,
        "area_mean_abs_diff_m2": float(np.mean(np.abs(af - ap))) if len(ap) else None,
        "drop_mean_abs_diff_m": float(np.mean(np.abs(df - dp))) if len(dp) else None,
        "speedup": paper.seconds_per_sample / fast.seconds_per_sample
        if fast.seconds_per_sample > 0
        else None,
    }


def run_analyze(job: AnalyzeJob) -> AnalyzeResult:
    """Analyse a dataset as the paper's section 4 does; write press_effect.json and .png.

    The output folder is checked before the dataset is read; both files are rendered into
    memory and written together (both land, or neither changes).

    Raises:
        InputError: unreadable dataset, no samples, an output folder that cannot be written
            (said before any work), or a full disk.
    """
    out_dir = check_output_path(
        job.out_dir,
        folder=True,
        needs_bytes=MIN_OUTPUT_BYTES,
        files={"press_effect.json": ANALYSIS, "press_effect.png": PNG},
        inputs=[("", job.dataset_path)],
        force=job.force,
    )
    dataset = load_dataset(job.dataset_path)
    n = dataset.n_samples if job.max_samples is None else min(job.max_samples, dataset.n_samples)
    if n < 3:
        raise InputError(
            f"{job.dataset_path}: {dataset.n_samples} presses; the analysis needs at least 3"
        )
    methods = ("delaunay", "bin") if job.fast_path else ("delaunay",)
    workers = job.workers if job.workers is not None else min(os.cpu_count() or 1, 8)
    if n < 60:
        workers = 0  # starting a process costs more than it saves
    show = sys.stderr.isatty() if job.progress is None else job.progress
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=n * len(methods), unit="press", desc="analyze", file=sys.stderr)
    try:
        results = _analyze_parallel(Path(job.dataset_path), dataset, n, methods, workers, bar)
    finally:
        if bar is not None:
            bar.close()
    paper = results["delaunay"]
    fast = results.get("bin")
    kinds = tuple(KINDS[int(k)] for k in dataset.kind[:n])
    doc: dict[str, Any] = {
        "format_version": ANALYSIS_FORMAT_VERSION,
        "dataset": str(job.dataset_path),
        "n_samples": n,
        "n_doughs": len(np.unique(dataset.dough_id[:n])),
        "kinds": {k: kinds.count(k) for k in KINDS},
        "r_area": _finite(paper.area.r),
        "r_depth": _finite(paper.depth.r),
        "paper": {"r_area": PAPER_R_AREA, "r_depth": PAPER_R_DEPTH},
        "grid": {
            "squares": GRID_CELLS,
            "square_m": GRID_CELL_M,
            "min_drop_m": MIN_DROP_M,
            "min_height_m": MIN_HEIGHT_M,
        },
        "delaunay": _path_dict(paper, kinds),
    }
    if fast is not None:
        doc["fast"] = _path_dict(fast, kinds)
        doc["fast_vs_delaunay"] = _comparison(paper, fast)
    json_path, png_path = out_dir / "press_effect.json", out_dir / "press_effect.png"
    write_files_atomic({json_path: json_bytes(doc), png_path: fig3_png(paper, fast, kinds)})
    return AnalyzeResult(n, paper, fast, kinds, json_path, png_path, extra=doc)


def fig3_png(paper: PathResult, fast: PathResult | None, kinds: tuple[str, ...]) -> bytes:
    """The paper's Fig. 3: A_press and |dz_avg| against z_init, with the fitted lines."""
    from pinsa.plotting import figure_png, pyplot

    plt = pyplot()

    rows = [paper] if fast is None else [paper, fast]
    fig, axes = plt.subplots(
        len(rows), 2, figsize=(11, 4.2 * len(rows)), constrained_layout=True, squeeze=False
    )
    kind_arr = np.array(kinds)
    colours = {"highest": "tab:blue", "random": "tab:orange"}
    for row, res in zip(axes, rows, strict=True):
        z, a, d = res.columns()
        for ax, y, fit, scale, label, paper_r in (
            (row[0], a, res.area, 1e4, "affected area A_press [cm$^2$]", PAPER_R_AREA),
            (row[1], d, res.depth, 1e3, "mean height drop |Δz_avg| [mm]", PAPER_R_DEPTH),
        ):
            for k, colour in colours.items():
                sel = kind_arr == k
                if sel.any():
                    ax.scatter(
                        z[sel] * 1e3,
                        y[sel] * scale,
                        s=6,
                        alpha=0.5,
                        color=colour,
                        label=f"{k} point ({int(sel.sum())})",
                    )
            if math.isfinite(fit.slope) and len(z):
                zz = np.linspace(z.min(), z.max(), 2)
                ax.plot(
                    zz * 1e3,
                    (fit.slope * zz + fit.intercept) * scale,
                    "k-",
                    lw=1.2,
                    label=f"fit, r = {fit.r:.2f} (paper {paper_r:.2f})",
                )
            ax.set_xlabel("initial height at the press point z_init [mm]")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="upper left")
        row[0].set_title(f"{res.method} height maps: affected area")
        row[1].set_title(f"{res.method} height maps: height decrease")
    fig.suptitle(f"Press effect vs initial height ({len(paper.effects)} presses; paper Fig. 3)")
    return figure_png(fig, dpi=100)
