"""Calibrate the simulated world to part of the paper's figures; hold out the rest as the check.

The world's free parameters (the dough material of ``[dough]``, the hand's tilt of ``[hand]``
and the Human-like pressing areas the paper leaves open) are fitted on the dough model alone,
without the camera, to four published figures (``FIT_TARGETS``): Greedy's and Human-like's
presses N_a in Table 1 and the two Fig. 3 correlations. Everything else in Table 1 (NN-Greedy,
Greedy-random, every time T and every frequency N_a/s) is never in the objective: the check
runs the simulated station on those (``run_station_check``) and compares them with the paper.

::

    model-only episode (run_model_episode): the loop on the model station (pinsa.sim.model)
        seed -> Dough.random(dough, rng, hand)
        scan:  cloud = the true height field's cells + the camera's depth noise,
               state = measure(cloud)
        end:   the loop's: Task rules (flat / budget / stall), ROI side, a failed press
        press: strategy.safe_plan(state, rng), each point Dough.press(xy, yaw)
    objective(world) = sum over the targets of ((figure - paper) / paper)^2
        Greedy and Human-like N_a: means over CALIBRATION_SEEDS (never the benchmark's 0-19),
            a dough not flat counted as the budget, scaled by STATION_OVER_MODEL
        Fig. 3 r's: press_effects (sample_press_effects) on FIG3_CHUNKS fixed generators
    fit = a cheap Sobol screen of the unit box, its best in full, then bounded Nelder-Mead

The model-only episode is the loop on the model station, as collect's ``--backend model``
runs it, with the strategy's whole plan pressed per scan, so its presses and scans are what
the station would count if the camera saw the height field with its noise but nothing else of
its view (occlusion, pixel footprint, segmentation); on the default world and calibration seeds the
station needs ~10 % fewer presses, which ``STATION_OVER_MODEL`` corrects (``bench_paper``
reports both on the benchmark's seeds). Time is not fitted: the paper profile's T is linear
in presses and scans per strategy (``LinearTiming``), measured on the station.

The Human-like areas are class attributes of ``HumanLike``; here they are set on the
instance (``HumanLikeAreas.apply``) for the model-only runs, and in the station check on the
class inside each worker process, for that worker's lifetime only (``run_station_check``).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from pinsa.backends.factory import open_station
from pinsa.config import StationConfig, model_station
from pinsa.dough import DoughParams, HandParams
from pinsa.dough.calibration import sample_press_effects
from pinsa.learning.fit import PARAMETER_BOXES, FreeParameter
from pinsa.loop import run_episode
from pinsa.strategies.base import Strategy, StrategyContext, make_strategy

if TYPE_CHECKING:
    from pinsa.bench.table1 import EpisodeRow

Array = NDArray[np.float64]

#: The paper's figures the fit uses (Table 1 N_a; Fig. 3, section 4's r values).
FIT_TARGETS: dict[str, float] = {
    "greedy_presses": 30.0,
    "human_like_presses": 40.0,
    "r_area": 0.73,
    "r_depth": 0.58,
}
#: Station N_a over model-only N_a, the default world on calibration seeds 100-119 (measured
#: once with ``run_station_check`` and ``run_model_episode``): Greedy 28.3 / 31.5, Human-like
#: 63.8 / 68.75 (Greedy-random, not used: 36.9 / 39.9). The camera's view of the dough lets the
#: station end ~10 % sooner than the model with its noise; the fit scales the model's N_a by
#: these, so it aims at the station's. ``bench_paper`` reports both on the benchmark's seeds.
STATION_OVER_MODEL: dict[str, float] = {
    "greedy_presses": 28.3 / 31.5,
    "human_like_presses": 63.8 / 68.75,
}
#: Dough seeds of the model-only episodes the fit averages over; the benchmark uses 0-19.
CALIBRATION_SEEDS: tuple[int, ...] = tuple(range(100, 120))
#: Fig. 3 samples: each chunk is ``press_effects`` on ``default_rng([FIG3_SEED, k])``.
FIG3_SEED = 100
FIG3_CHUNKS = 6
FIG3_DOUGHS_PER_CHUNK = 5
FIG3_PRESSES = 20
#: The strategies whose N_a the fit uses.
FIT_STRATEGIES = ("greedy", "human-like")


@dataclass(frozen=True)
class HumanLikeAreas:
    """The Human-like pressing areas (``HumanLike``'s class attributes) the paper leaves open.

    Attributes:
        spacing_m: distance between spine points (paper: 2 cm).
        jitter_m: width of each area along the spine.
        lateral_fraction: share of the dough's half-width an area reaches across the spine.
    """

    spacing_m: float = 0.02
    jitter_m: float = 0.02
    lateral_fraction: float = 0.5

    def apply(self, strategy: Strategy) -> None:
        """Set these areas on one Human-like strategy instance (its class is left alone)."""
        for f in dataclasses.fields(self):
            setattr(strategy, f.name, getattr(self, f.name))


@dataclass(frozen=True)
class World:
    """What the fit may change: the dough material, the hand, the Human-like areas."""

    dough: DoughParams = field(default_factory=DoughParams)
    hand: HandParams = field(default_factory=HandParams)
    human_like: HumanLikeAreas = field(default_factory=HumanLikeAreas)

    def station_toml(self) -> str:
        """``[dough]`` and ``[hand]`` with the values that differ from the shipped defaults.

        A station file holding only these loads as the default station with this world's dough
        and hand (missing keys keep their defaults). The Human-like areas have no section.
        """
        from pinsa.tomlout import dumps

        doc = {}
        for name, value, default in (
            ("dough", self.dough, DoughParams()),
            ("hand", self.hand, HandParams()),
        ):
            changed = {
                f.name: getattr(value, f.name)
                for f in dataclasses.fields(value)
                if getattr(value, f.name) != getattr(default, f.name)
            }
            if changed:
                doc[name] = changed
        return dumps(doc)


#: The paper fit's own boxes, for five of the ten values it fits, where they differ from the
#: one table (``PARAMETER_BOXES``, the boxes ``pinsa fit`` searches). The two fits chose their
#: boxes separately and neither wrote down why; what keeps these now: the recorded calibration
#: (``bench_paper``, BENCHMARKS.md's "Fitted values" table) searched these boxes and keeps its
#: points as unit coordinates in them (``fit.json``'s ``best_unit``, which ``bench_paper
#: --reuse`` maps back with ``world_at``), so another box would move the recorded world; and
#: ``pinsa fit``'s wider boxes keep a stiff station dough off their walls (its tests identify a
#: spring-back of 0.4, the top of this one).
PAPER_BOXES: dict[str, tuple[float, float]] = {
    "dough.spring_back": (0.0, 0.4),
    "dough.max_slope": (1.0, 4.0),
    "dough.axial_flow": (0.5, 0.99),
    "dough.bulge_m": (0.002, 0.02),
    "hand.tilt_deg": (10.0, 40.0),
}


def _paper_box(key: str) -> FreeParameter:
    p = PARAMETER_BOXES[key]
    if key not in PAPER_BOXES:
        return p
    low, high = PAPER_BOXES[key]
    return dataclasses.replace(p, low=low, high=high)


#: The fitted values and their boxes, in the order of the fit's unit coordinates;
#: ``human_like.spacing_m`` is the paper's 2 cm and is not fitted.
FREE_PARAMETERS: tuple[FreeParameter, ...] = tuple(
    _paper_box(k)
    for k in (
        "dough.spring_back",
        "dough.max_slope",
        "dough.axial_flow",
        "dough.bulge_m",
        "dough.flow_width_m",
        "dough.ring_width_m",
        "dough.source_slope",
        "hand.tilt_deg",
        "human_like.jitter_m",
        "human_like.lateral_fraction",
    )
)


def world_at(
    unit: Sequence[float] | Array,
    base: World | None = None,
    params: Sequence[FreeParameter] = FREE_PARAMETERS,
) -> World:
    """The world at a point of the unit box (the other values from ``base``).

    Raises:
        ValueError: ``unit`` has not one coordinate per parameter, or the world is invalid.
    """
    base = base if base is not None else World()
    if len(unit) != len(params):
        raise ValueError(f"need {len(params)} unit coordinates, got {len(unit)}")
    changes: dict[str, dict[str, Any]] = {"dough": {}, "hand": {}, "human_like": {}}
    for p, u in zip(params, unit, strict=True):
        changes[p.section][p.name] = p.value(float(u))
    world = World(
        dough=dataclasses.replace(base.dough, **changes["dough"]),
        hand=dataclasses.replace(base.hand, **changes["hand"]),
        human_like=dataclasses.replace(base.human_like, **changes["human_like"]),
    )
    world.dough.validate()
    world.hand.validate()
    return world


def unit_of(world: World, params: Sequence[FreeParameter] = FREE_PARAMETERS) -> Array:
    """A world's coordinates in the unit box (outside [0, 1] when a value is off the box)."""
    return np.array([p.unit(float(getattr(getattr(world, p.section), p.name))) for p in params])


@dataclass(frozen=True)
class ModelEpisode:
    """One model-only episode's figures.

    Attributes:
        strategy: the strategy's name.
        seed: the dough's seed.
        outcome: ``flat``, ``max_presses``, ``stalled``, ``aborted`` or ``perception_failed``.
        presses: presses made (N_a).
        scans: scans taken, the last one included.
        final_height_m: H of the last scan.
    """

    strategy: str
    seed: int
    outcome: str
    presses: int
    scans: int
    final_height_m: float


def make_world_strategy(name: str, world: World, config: StationConfig) -> Strategy:
    """The registered strategy ``name`` for ``world`` (Human-like gets the world's areas)."""
    context = StrategyContext.of(config, dough=world.dough, hand=world.hand)
    strategy = make_strategy(name, context)
    if name == "human-like":
        world.human_like.apply(strategy)
    return strategy


def camera_depth_sigma_m(config: StationConfig) -> float:
    """The simulated camera's depth noise at the board's origin (``[noise]``, ``[camera]``)."""
    cam = np.asarray(config.camera.position_world_m, dtype=float)
    board = np.asarray(config.board.origin_world_m, dtype=float)
    distance = float(np.linalg.norm(cam - board))
    return float(config.noise.sigma_m_at_1m * distance**config.noise.sigma_exponent)


def run_model_episode(
    strategy: str | Strategy,
    seed: int,
    world: World | None = None,
    config: StationConfig | None = None,
    depth_noise_m: float | None = None,
) -> ModelEpisode:
    """Flatten dough ``seed`` of ``world`` with a strategy, on the model station.

    The loop (``pinsa.loop.run_episode``) on the camera-free model station
    (``pinsa.sim.model``): each scan's state is ``measure`` of the true height field's cells,
    their heights blurred by ``depth_noise_m``; every point the strategy plans for a scan is
    pressed (up to the press budget) before the next. It ends as every episode does: the
    task's rules, the dough at the ROI's side, or a press the model's grid cannot hold (a
    failed press).

    Why the noise: on the exact height field the highest 5 mm cell is decided by ties and
    sub-millimetre differences the camera never sees, and Greedy keeps pressing the same few
    plateaus; with any noise from 0.5 to 2 mm its mean N_a over 20 seeds falls from ~37 to ~32
    (the station, with its camera: ~29). So by default the heights get the station camera's
    noise (``camera_depth_sigma_m``), drawn by the model camera from a generator spawned from
    the dough's as the simulated camera's is, so the strategy's own draws are the station's.

    Args:
        strategy: a registered name (built by ``make_world_strategy``) or a strategy.
        seed: the dough: ``Dough.random(world.dough, default_rng(seed), world.hand)``; the same
            generator then draws the strategy's random choices, as on the station.
        world: the dough, hand and Human-like areas (None: the shipped defaults).
        config: the task's end rules, workspace, ROI and camera (None: the shipped station).
        depth_noise_m: standard deviation of the height noise (None: the camera's; 0: exact).
    """
    world = world if world is not None else World()
    config = config if config is not None else StationConfig()
    if isinstance(strategy, str):
        strategy = make_world_strategy(strategy, world, config)
    sigma = camera_depth_sigma_m(config) if depth_noise_m is None else float(depth_noise_m)
    cfg = model_station(config.replace(dough=world.dough, hand=world.hand), sigma)
    rng = np.random.default_rng(seed)
    with open_station(cfg, rng) as station:
        episode = run_episode(station, strategy, cfg, rng)
    return ModelEpisode(
        strategy=strategy.name,
        seed=seed,
        outcome=episode.outcome,
        presses=episode.presses,
        scans=episode.n_scans,
        final_height_m=episode.final_height_m,
    )


def _episode_task(args: tuple[str, int, World]) -> ModelEpisode:
    name, seed, world = args
    return run_model_episode(name, seed, world)


#: The Fig. 3 sampler (a press off the grid ends that dough; kept under this name for callers).
press_effects = sample_press_effects


def model_episodes(
    world: World, strategies: Sequence[str], seeds: Sequence[int], workers: int = 2
) -> list[ModelEpisode]:
    """``run_model_episode`` for every (strategy, seed), in that order, in ``workers`` processes."""
    with _pool(workers) as map_fn:
        return list(map_fn(_episode_task, [(s, seed, world) for s in strategies for seed in seeds]))


def _fig3_task(args: tuple[int, World]) -> tuple[Array, Array, Array]:
    k, world = args
    return press_effects(
        world.dough,
        np.random.default_rng([FIG3_SEED, k]),
        FIG3_DOUGHS_PER_CHUNK,
        FIG3_PRESSES,
        hand=world.hand,
    )


@dataclass(frozen=True)
class WorldFigures:
    """The fitted figures of one world, measured on the dough model.

    Attributes:
        greedy_presses: Greedy's mean N_a over the seeds, an episode that did not end flat
            counted as the press budget (100).
        human_like_presses: Human-like's mean N_a, counted the same way.
        r_area: Fig. 3's r(initial height at the press point, affected area).
        r_depth: Fig. 3's r(initial height, mean height drop).
        episodes: every model-only episode, by strategy then seed.
        fig3_presses: presses the r's were computed over.
    """

    greedy_presses: float
    human_like_presses: float
    r_area: float
    r_depth: float
    episodes: tuple[ModelEpisode, ...] = ()
    fig3_presses: int = 0

    def target(self, name: str) -> float:
        """The figure of ``FIT_TARGETS`` key ``name``."""
        value: float = getattr(self, name)
        return value

    def mean(self, strategy: str, metric: str) -> float:
        """Mean of an episode metric (``presses``, ``scans``) over ``strategy``'s episodes."""
        v = [getattr(e, metric) for e in self.episodes if e.strategy == strategy]
        return float(np.mean(v)) if v else float("nan")

    def not_flat(self, strategy: str) -> int:
        """How many of ``strategy``'s episodes did not end flat."""
        return sum(1 for e in self.episodes if e.strategy == strategy and e.outcome != "flat")


def _r(x: Array, y: Array) -> float:
    if x.size < 3 or float(np.std(x)) == 0.0 or float(np.std(y)) == 0.0:
        return 0.0
    return float(np.corrcoef(x, y)[0, 1])


MapFn = Callable[[Callable[[Any], Any], Sequence[Any]], list[Any]]


def _serial_map(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    return [fn(x) for x in items]


def evaluate_world(
    world: World,
    seeds: Sequence[int] = CALIBRATION_SEEDS,
    fig3_chunks: int = FIG3_CHUNKS,
    map_fn: MapFn | None = None,
) -> WorldFigures:
    """Measure a world's fitted figures on the dough model.

    Args:
        world: the world.
        seeds: the doughs of the Greedy and Human-like episodes.
        fig3_chunks: how many Fig. 3 generators (``FIG3_DOUGHS_PER_CHUNK`` doughs each).
        map_fn: an order-keeping map (e.g. a process pool's ``map``); None: in this process.
    """
    run = map_fn if map_fn is not None else _serial_map
    jobs: list[Any] = [(name, s, world) for name in FIT_STRATEGIES for s in seeds]
    fig3: list[Any] = [(k, world) for k in range(fig3_chunks)]
    # the Fig. 3 chunks first: they are the longest items, so a pool balances better
    out = run(_dispatch, [("fig3", a) for a in fig3] + [("episode", a) for a in jobs])
    chunks = out[: len(fig3)]
    episodes = tuple(out[len(fig3) :])
    if chunks:
        z = np.concatenate([c[0] for c in chunks])
        area = np.concatenate([c[1] for c in chunks])
        drop = np.concatenate([c[2] for c in chunks])
    else:
        z = area = drop = np.zeros(0)
    cap = StationConfig().task.max_presses
    # an episode that did not end flat (the budget, a stall, the dough off the grid) needed at
    # least the budget: counted so, a world where doughs fail is never cheap
    g = [e.presses if e.outcome == "flat" else cap for e in episodes if e.strategy == "greedy"]
    h = [e.presses if e.outcome == "flat" else cap for e in episodes if e.strategy == "human-like"]
    return WorldFigures(
        greedy_presses=float(np.mean(g)) if g else float("nan"),
        human_like_presses=float(np.mean(h)) if h else float("nan"),
        r_area=_r(z, area),
        r_depth=_r(z, drop),
        episodes=episodes,
        fig3_presses=int(z.size),
    )


def _dispatch(item: tuple[str, Any]) -> Any:
    kind, args = item
    return _fig3_task(args) if kind == "fig3" else _episode_task(args)


def loss(
    figures: WorldFigures,
    targets: dict[str, float] | None = None,
    station_factor: dict[str, float] | None = None,
) -> float:
    """The objective: the sum over the targets of the squared relative error.

    Every target counts alike: an N_a 10 % off costs what an r 10 % off does. A model-only
    figure is first scaled by its ``station_factor`` (default ``STATION_OVER_MODEL``; 1 where
    it has none), so the fit aims at what the station would measure.
    """
    targets = targets if targets is not None else FIT_TARGETS
    factor = station_factor if station_factor is not None else STATION_OVER_MODEL
    return float(
        sum(((factor.get(k, 1.0) * figures.target(k) - v) / v) ** 2 for k, v in targets.items())
    )


@dataclass(frozen=True)
class Evaluation:
    """One point the fit tried: its unit coordinates, figures and loss."""

    unit: tuple[float, ...]
    figures: WorldFigures
    loss: float
    phase: str


@dataclass(frozen=True)
class FitResult:
    """What ``fit_world`` found.

    Attributes:
        world: the best world tried.
        figures: its figures.
        loss: its loss.
        default_figures: the shipped world's figures on the same seeds.
        default_loss: their loss.
        evaluations: every point tried, in order (the default first).
        wall_s: the fit's wall time.
        workers: processes it used.
    """

    world: World
    figures: WorldFigures
    loss: float
    default_figures: WorldFigures
    default_loss: float
    evaluations: tuple[Evaluation, ...]
    wall_s: float
    workers: int


@contextmanager
def _pool(workers: int) -> Iterator[MapFn]:
    if workers <= 1:
        yield _serial_map
        return
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers) as pool:
        yield lambda fn, items: pool.map(fn, items, chunksize=1)


def fit_world(
    base: World | None = None,
    params: Sequence[FreeParameter] = FREE_PARAMETERS,
    seeds: Sequence[int] = CALIBRATION_SEEDS,
    screen: int = 32,
    screen_seeds: int = 8,
    screen_fig3_chunks: int = 2,
    finalists: int = 3,
    polish: int = 40,
    workers: int = 2,
    fig3_chunks: int = FIG3_CHUNKS,
    on_evaluation: Callable[[Evaluation], None] | None = None,
) -> FitResult:
    """Fit the free parameters to ``FIT_TARGETS`` on the dough model.

    Three phases: a scrambled Sobol sample of the unit box (``scipy.stats.qmc``, seed 0)
    evaluated cheaply (the first ``screen_seeds`` seeds, ``screen_fig3_chunks`` Fig. 3 chunks);
    the ``finalists`` best of it, and the defaults, evaluated in full; then bounded
    Nelder-Mead (``scipy.optimize.minimize``) in full from the best of those, for ``polish``
    points. Deterministic: the same arguments give the same points and the same world.

    Why these optimisers: the objective is a mean of whole press counts over fixed seeds (and
    correlations over fixed presses), a piecewise-constant function of the parameters with
    jumps wherever one episode ends a press earlier or a dough stops ending flat;
    finite-difference gradients are zero or huge, so gradient methods (and the quasi-Newton
    models of L-BFGS-B) are blind. Each point costs seconds, so a population method
    (differential evolution: thousands of points) does not fit ten minutes. Nelder-Mead uses
    function values only and ranks them, so jumps do not mislead it, and its simplex (a fifth
    of the box per side, adaptive coefficients for ten dimensions) steps over the plateaus;
    but it is local, and the defaults lie in a basin far from the Human-like target, hence
    the space-filling screen first, cheap because only a ranking is needed there.

    Args:
        base: the world the unfitted values come from (None: the shipped defaults).
        params: the fitted values and their boxes.
        seeds: the doughs of the model-only episodes (keep them off the benchmark's 0-19).
        screen: Sobol points (rounded up to a power of two).
        screen_seeds: how many of ``seeds`` the screen uses.
        screen_fig3_chunks: Fig. 3 chunks of the screen.
        finalists: screened points evaluated in full.
        polish: Nelder-Mead points (evaluated in full).
        workers: processes (the episodes and Fig. 3 chunks of each point run in parallel).
        fig3_chunks: Fig. 3 chunks of a full evaluation.
        on_evaluation: called with every point tried (progress).
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    base = base if base is not None else World()
    t0 = time.perf_counter()
    evaluations: list[Evaluation] = []
    n = len(params)

    with _pool(workers) as map_fn:

        def evaluate(u: Array, phase: str, full: bool = True) -> float:
            u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
            world = world_at(u, base, params)
            if full:
                figs = evaluate_world(world, seeds, fig3_chunks, map_fn)
            else:
                figs = evaluate_world(world, seeds[:screen_seeds], screen_fig3_chunks, map_fn)
            ev = Evaluation(tuple(float(x) for x in u), figs, loss(figs), phase)
            evaluations.append(ev)
            if on_evaluation is not None:
                on_evaluation(ev)
            return ev.loss

        evaluate(np.clip(unit_of(base, params), 0.0, 1.0), "default")
        m = 2 ** math.ceil(math.log2(max(screen, 1)))
        for u in qmc.Sobol(n, scramble=True, seed=0).random(m):
            evaluate(u, "screen", full=False)
        ranked = sorted((e for e in evaluations if e.phase == "screen"), key=lambda e: e.loss)
        for e in ranked[:finalists]:
            evaluate(np.array(e.unit), "finalist")
        full = [e for e in evaluations if e.phase in ("default", "finalist")]
        x0 = np.array(min(full, key=lambda e: e.loss).unit)
        if polish > n + 1:
            # a simplex a fifth of the box wide, stepping away from the box's nearer wall
            simplex = np.tile(x0, (n + 1, 1))
            for i in range(n):
                simplex[i + 1, i] = x0[i] + (0.2 if x0[i] <= 0.5 else -0.2)
            minimize(
                lambda u: evaluate(u, "nelder-mead"),
                x0,
                method="Nelder-Mead",
                bounds=[(0.0, 1.0)] * n,
                options={
                    "maxfev": polish,
                    "initial_simplex": simplex,
                    "adaptive": True,
                    "xatol": 1e-3,
                    "fatol": 1e-4,
                },
            )
    full = [e for e in evaluations if e.phase != "screen"]
    best = min(full, key=lambda e: e.loss)
    default = evaluations[0]
    return FitResult(
        world=world_at(best.unit, base, params),
        figures=best.figures,
        loss=best.loss,
        default_figures=default.figures,
        default_loss=default.loss,
        evaluations=tuple(evaluations),
        wall_s=time.perf_counter() - t0,
        workers=workers,
    )


# --- the station check ---------------------------------------------------------------------


@dataclass(frozen=True)
class LinearTiming:
    """T on a timing profile as ``press_s[strategy] * N_a + scan_s * N_scans``.

    Measured from station episodes: each strategy's press time over its presses (Human-like's
    short hops make its presses quicker), and one scan time over all scans.
    """

    press_s: dict[str, float]
    scan_s: float

    def duration_s(self, strategy: str, presses: float, scans: float) -> float:
        """The predicted T."""
        return self.press_s[strategy] * presses + self.scan_s * scans


def fit_linear_timing(rows: Sequence[EpisodeRow]) -> LinearTiming:
    """Per-press and per-scan times from station episodes (``pinsa.bench.table1.EpisodeRow``)."""
    press: dict[str, float] = {}
    for s in sorted({r.strategy for r in rows}):
        mine = [r for r in rows if r.strategy == s]
        n = sum(r.presses for r in mine)
        press[s] = sum(r.press_time_s for r in mine) / n if n else float("nan")
    scans = sum(r.scans for r in rows)
    return LinearTiming(press, sum(r.scan_time_s for r in rows) / scans if scans else math.nan)


def _run_spec_with_areas(item: tuple[Any, HumanLikeAreas]) -> EpisodeRow:
    """``pinsa.bench.table1.run_spec`` with the Human-like areas set on the class meanwhile.

    Runs in a spawned worker of its own pool, so the class attributes change in that process
    only, and they are put back afterwards.
    """
    from pinsa.bench.table1 import run_spec
    from pinsa.strategies.human_like import HumanLike

    spec, areas = item
    names = [f.name for f in dataclasses.fields(areas)]
    saved = {k: getattr(HumanLike, k) for k in names}
    try:
        for k in names:
            setattr(HumanLike, k, getattr(areas, k))
        return run_spec(spec)
    finally:
        for k, v in saved.items():
            setattr(HumanLike, k, v)


def run_station_check(
    strategies: Sequence[str],
    seeds: Sequence[int],
    station_path: str | Path | None,
    model_path: str | Path | None,
    areas: HumanLikeAreas | None = None,
    workers: int = 2,
    timing: str = "paper",
) -> list[EpisodeRow]:
    """Run strategies on the simulated station (``pinsa bench``'s episodes) with given areas.

    Each episode is ``pinsa.bench.table1.run_spec``, exactly what ``pinsa bench`` runs, in a
    spawned pool; the Human-like areas are set on ``HumanLike`` inside the workers (the parent's
    class is never touched).

    Args:
        strategies: registered names.
        seeds: the doughs.
        station_path: the station file (None: the shipped station).
        model_path: the predictor for nn-greedy.
        areas: the Human-like areas (None: the class's own).
        workers: processes.
        timing: the timing profile.

    Returns:
        One row per (strategy, seed), in strategy then seed order.
    """
    from pinsa.bench.table1 import EpisodeSpec

    areas = areas if areas is not None else HumanLikeAreas()
    station = str(station_path) if station_path is not None else None
    model = str(model_path) if model_path is not None else None
    items = [
        (EpisodeSpec(s, seed, timing, station, model, None), areas)
        for s in strategies
        for seed in seeds
    ]
    if workers <= 1:
        return [_run_spec_with_areas(x) for x in items]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers) as pool:
        return list(pool.map(_run_spec_with_areas, items, chunksize=1))


def _predictor_task(item: tuple[str, str | None]) -> str:
    from pinsa.bench.table1 import ensure_predictor

    folder, station = item
    return str(ensure_predictor(Path(folder), station, False))


def prepare_predictors(
    items: Sequence[tuple[str | Path, str | Path | None]], workers: int = 2
) -> list[Path]:
    """NN-Greedy's predictor for each (folder, station file), as ``pinsa bench`` makes its own.

    Each is ``pinsa.bench.table1.ensure_predictor``: ``folder/model.pt`` when it exists, else
    ``PREDICTOR_PRESSES`` station presses from collection seed ``PREDICTOR_SEED`` on that
    station, then training; the stations are prepared in parallel processes.
    """
    jobs = [(str(f), str(s) if s is not None else None) for f, s in items]
    if workers <= 1 or len(jobs) <= 1:
        return [Path(_predictor_task(j)) for j in jobs]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(min(workers, len(jobs))) as pool:
        return [Path(p) for p in pool.map(_predictor_task, jobs, chunksize=1)]
