"""Gymnasium environments: one press per ``step``, on the simulated station or on the dough model.

Two environments, registered when this module is imported (Gymnasium is the optional ``gym``
extra; ``import pinsa`` never needs it):

- ``pinsa/DoughFlatten-v0`` (``DoughFlattenEnv``): the simulated station of ``open_station``,
  stepped through the loop's own pieces (``pinsa.loop``): Home, marker calibration, capture,
  segmentation, measurement, the press, its fault responses and the end rules, exactly as
  ``run_episode`` runs them with a one-press plan per scan. ~0.3-0.7 s a step (a render and a
  segmentation per scan).
- ``pinsa/DoughFlattenModel-v0`` (``DoughFlattenModelEnv``): the dough model alone (no camera,
  no arm), as ``press_dough_on_model`` presses it; the observation comes from the true height
  field. ~1,300 steps a second on a core: one ``Dough.press`` (compiled, ~0.25 ms) is a third
  of a step, the scan's cloud and ``measure()`` another third, the engine's records and end
  rules and the height map the rest (``benchmarks/bench_gym.py``).

``gymnasium.make_vec("pinsa/DoughFlattenModel-v0", num_envs=N)`` gives the model env's batch
(``DoughFlattenModelVectorEnv``, its ``vector_entry_point``): N envs stepped in this process, or
with ``workers=W`` in W processes, one request per worker and step; ``vectorization_mode="sync"``
or ``"async"`` gives Gymnasium's own over the single env. All three return, env by env, what N
single envs return (``NEXT_STEP`` autoreset; ``tests/test_gym_vector.py``).

::

    reset(seed) --> open_station / new_dough (same seed: same dough as ``pinsa run --seed``)
                    calibrate (station), first scan --> obs, info
    step(action) --> (x, y, yaw) = PressMapping.to_press(action) --> one press
                     Home + scan (station) / true field (model) --> obs, reward = -dt, info
                     Task end rules: flat -> terminated; max_presses, stalled -> truncated
                     not flat: the last reward charges the rest of the budget (below)

Spaces (both environments): the observation is a ``Dict`` of ``height_map_m`` (``map_cells`` x
``map_cells`` float32 heights in metres over the board workspace, row = board y, column = board
x, 0 where there is no dough; ``pinsa.perception.heightmap`` cells) and ``height_m`` (H, shape
(1,)); the action is a ``Box([-1, 1]^3)``: x and y across ``[board] workspace_m``, yaw over
``[-pi, pi]`` (``PressMapping``).

Reward: minus the simulated time the press and the scan after it take, the station's clock
(``DoughFlattenEnv``) or the ``paper`` timing profile's per-press and per-scan times on the model
(``pinsa.sim.robot.table1_fit``: 3.51 s and 4.39 s), charged at most ``step_bound_s`` (C) a step.
An episode that ends other than flat (``max_presses``, ``stalled``, ``aborted``,
``perception_failed``, ``dry_run``) is charged on its last step the rest of its press budget at C
and one C more: it returns ``failure_return`` = -(N + 1) C, N = ``[task] max_presses``. So
failing never pays: with C > 0,

    return(any flat episode) >= -N C > -(N + 1) C = return(any other episode),

as a flat episode takes at most N steps, each charged at most C (a step that does not end the
episode presses once, a failed press counting in N_a as in the loop, and the N-th press ends
it). Time alone would pay for failing: pressing empty board until the stall rule ends the
episode takes 87 s on the model, Greedy, which flattens, 245 to 269 s. C is the most one step
takes: on the model ``press_s + scan_s``, what every step takes; on the station
``station_step_bound_s`` (32 s on the shipped station, whose steps take 7.5-9 s), derived from
the timing profile, which only time-scaled motions, injected faults or a measured processing
slower than the paper's latency can exceed (such a step is charged C: the inequality holds).

``step`` after the end (``terminated`` or ``truncated``) raises ``gymnasium.error.ResetNeeded``,
the error of Gymnasium's ``OrderEnforcing`` wrapper for a step before ``reset``; an action that is
not three finite numbers (NaN, inf) raises ``ValueError`` naming it. Both envs, same messages.

``info`` (every step and reset): ``presses`` (N_a), ``scans``, ``time_s`` (T so far),
``outcome`` and ``reason`` (``""`` until the episode ends; then one of ``pinsa.loop.OUTCOMES``),
``height_m`` (H), ``highest_xy_m`` and ``yaw_rad`` (the measured state's robust highest point and
spine yaw, which the height map alone cannot reproduce: ``GreedyPolicy`` reads them), and
``seed`` (the episode's dough seed).

Example:
    >>> import gymnasium
    >>> import pinsa.gym
    >>> env = gymnasium.make("pinsa/DoughFlattenModel-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs["height_map_m"].shape, info["presses"]
    ((64, 64), 0)
    >>> policy = pinsa.gym.GreedyPolicy(env.unwrapped.mapping)
    >>> obs, reward, terminated, truncated, info = env.step(policy(obs, info))
    >>> round(float(reward), 2), info["presses"]
    (-7.9, 1)
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
import os
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from pinsa.backends.factory import open_station, simulated
from pinsa.config import StationConfig, load_station, model_station, with_options
from pinsa.dough import Dough
from pinsa.errors import ConfigError, InputError
from pinsa.loop import OUTCOMES, Episode, Flattening
from pinsa.perception.heightmap import height_map
from pinsa.sim.model import MODEL_TIMING, build_model_station
from pinsa.station.base import Station
from pinsa.strategies.base import clip_to_workspace
from pinsa.types import DoughState, PressPoint

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
Obs = dict[str, F32]

STATION_ENV_ID = "pinsa/DoughFlatten-v0"
MODEL_ENV_ID = "pinsa/DoughFlattenModel-v0"
#: Outcomes that cut an episode short of a terminal state (``truncated``); the others terminate.
TRUNCATING = frozenset({"max_presses", "stalled"})
#: The ``paper`` profile's time per press and per scan on the model (``table1_fit``, s).
PAPER_PRESS_S = 3.51
PAPER_SCAN_S = 4.39
#: Pixels per height-map cell in ``render()``.
RENDER_SCALE = 4


@dataclass(frozen=True)
class PressMapping:
    """Actions in ``[-1, 1]^3`` to presses on the board, and the height map's cells.

    x and y span the workspace linearly (-1: its min side, +1: its max side); yaw is ``pi``
    times the third component. The height map is square, ``n_cells`` per side, centred on the
    workspace and as wide as its longer side.

    Attributes:
        workspace_m: ``[board] workspace_m`` (xmin, xmax, ymin, ymax).
        n_cells: height-map cells per side.
    """

    workspace_m: tuple[float, float, float, float]
    n_cells: int = 64

    @property
    def centre_xy_m(self) -> tuple[float, float]:
        """The board xy of the height map's centre (the workspace's)."""
        x0, x1, y0, y1 = self.workspace_m
        return (x0 + x1) / 2.0, (y0 + y1) / 2.0

    @property
    def cell_m(self) -> float:
        """The height map's cell size."""
        x0, x1, y0, y1 = self.workspace_m
        return max(x1 - x0, y1 - y0) / self.n_cells

    def to_press(self, action: ArrayLike) -> PressPoint:
        """The press an action asks for (components outside [-1, 1] are clipped)."""
        # Python floats: the same IEEE double arithmetic as numpy's scalars, a third of the time
        ax, ay, ayaw = (
            min(max(v, -1.0), 1.0) for v in np.asarray(action, dtype=np.float64).reshape(3).tolist()
        )
        x0, x1, y0, y1 = self.workspace_m
        x = x0 + (ax + 1.0) / 2.0 * (x1 - x0)
        y = y0 + (ay + 1.0) / 2.0 * (y1 - y0)
        return PressPoint((x, y), ayaw * math.pi, "action")

    def to_action(self, xy_m: ArrayLike, yaw_rad: ArrayLike) -> F32:
        """The action of a press (vectorised: ``xy_m`` (..., 2) and ``yaw_rad`` (...)).

        A point outside the workspace is clipped onto it, as ``Strategy.safe_plan`` clips.
        """
        xy = np.asarray(xy_m, dtype=np.float64)
        yaw = np.asarray(yaw_rad, dtype=np.float64)
        x0, x1, y0, y1 = self.workspace_m
        ax = 2.0 * (xy[..., 0] - x0) / (x1 - x0) - 1.0
        ay = 2.0 * (xy[..., 1] - y0) / (y1 - y0) - 1.0
        a = np.stack([ax, ay, yaw / math.pi], axis=-1)
        return np.clip(a, -1.0, 1.0).astype(np.float32)


class GreedyPolicy:
    """Greedy (paper Alg. 2) as a policy: press ``info``'s highest point, fingers along the spine.

    It reads ``info["highest_xy_m"]`` and ``info["yaw_rad"]`` (the measured ``DoughState``'s
    robust highest point and ``yaw_rad``; on the model env, the true field's), not the
    observation: the binned height map cannot reproduce the measurement's second-highest-per-cell
    peak nor its footprint spine. Batched infos (a vector env) give batched actions.

    Example:
        >>> policy = GreedyPolicy(PressMapping((-0.19, 0.19, -0.19, 0.19)))
        >>> policy({}, {"highest_xy_m": (0.0, 0.095), "yaw_rad": math.pi / 2}).tolist()
        [0.0, 0.5, 0.5]
    """

    def __init__(self, mapping: PressMapping) -> None:
        self.mapping = mapping

    def __call__(self, observation: Any, info: dict[str, Any]) -> F32:
        """The action pressing the highest point."""
        return self.mapping.to_action(info["highest_xy_m"], info["yaw_rad"])


def station_config(
    station_path: str | Path | None = None,
    world: str | None = None,
    config: StationConfig | None = None,
    max_presses: int | None = None,
) -> StationConfig:
    """The station the environments run: a file (or ``config``), a world, a press budget.

    Raises:
        ConfigError: a bad station file.
        InputError: an unknown world, or a press budget below 1.
    """
    cfg = config if config is not None else load_station(station_path)
    cfg = with_options(cfg, world)
    if max_presses is not None:
        if max_presses < 1:
            raise InputError(f"max_presses must be >= 1, got {max_presses}")
        cfg = cfg.replace(task=replace(cfg.task, max_presses=max_presses))
    return cfg


def station_step_bound_s(config: StationConfig, timing: str = "paper") -> float:
    """The most one step of the simulated station takes under a timing profile: its C (s).

    A step is a press (reach from Home, the line down, the line up), Home, and a scan that may be
    confirmed by a burst. Each motion is a rest-to-rest ruckig move, at most ``d / v + 2 (v / a +
    a / j)`` for a distance d (``t_acc = v / a + a / j`` to reach v, and a move too short to
    reach v takes less than ``2 t_acc``); joints move together, as long as the slowest, which
    moves at most from Home to its limit. Each look (the scan, the confirming burst) is at most
    ``capture_retries + 1`` attempts of the longer burst and one processing charge each: the
    profile's latency, or with ``measured`` (processing as measured) the ``paper`` profile's
    latency, which a scan's processing is well under. Not covered: a motion slowed by time
    scaling (TCP or joint speed over its limit), injected camera timeouts, a slower processing;
    a step that takes longer is charged this bound (module docstring).

    Raises:
        ConfigError: an unknown timing profile.

    Example:
        >>> round(station_step_bound_s(StationConfig()), 1)
        31.9
    """
    from pinsa.sim.robot import timing_profile

    profile = timing_profile(config.robot, timing)
    robot = config.robot

    def move_s(d: float, v: float, a: float, j: float) -> float:
        return d / v + 2.0 * (v / a + a / j)

    joint_s = profile.motion_overhead_s + max(
        move_s(math.radians(max(hi - home, home - lo)), v, a, j)
        for home, (lo, hi), v, a, j in zip(
            robot.home_joints_deg,
            robot.joint_limits_deg,
            profile.joint_speed_rad_s,
            profile.joint_accel_rad_s2,
            profile.joint_jerk_rad_s3,
            strict=True,
        )
    )
    line_s = profile.motion_overhead_s + move_s(
        robot.approach_height_m,
        profile.cartesian_speed_m_s,
        profile.cartesian_accel_m_s2,
        profile.cartesian_jerk_m_s3,
    )
    latency = (
        robot.paper_scan_latency_s if profile.scan_latency_s is None else profile.scan_latency_s
    )
    frames = max(config.perception.scan_frames, config.task.confirm_frames)
    frame_s = config.noise.average_frames / config.camera.fps
    look_s = (config.task.capture_retries + 1) * (frames * frame_s + latency)
    return 2.0 * joint_s + 2.0 * line_s + 2.0 * look_s


class _DoughEnv(gymnasium.Env[Obs, F32]):
    """What both environments share: spaces, seeding, the info dict, the reward and ``render``.

    Attributes:
        step_bound_s: C, the most a step is charged (module docstring); set by each env.
    """

    step_bound_s: float

    # Gymnasium reads it off the class (``make`` checks ``render_mode`` before building one)
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(self, config: StationConfig, map_cells: int, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode {render_mode!r}: known: rgb_array")
        if isinstance(map_cells, bool) or not isinstance(map_cells, int) or map_cells < 2:
            raise InputError(f"map_cells must be an integer >= 2, got {map_cells!r}")
        self.config = config
        self.render_mode = render_mode
        self.mapping = PressMapping(config.board.workspace_m, map_cells)
        top = np.float32(config.perception.roi_m[5])
        self._top = top
        self.observation_space = spaces.Dict(
            {
                "height_map_m": spaces.Box(0.0, top, (map_cells, map_cells), np.float32),
                "height_m": spaces.Box(0.0, top, (1,), np.float32),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self._map: F32 = np.zeros((map_cells, map_cells), np.float32)
        self._height_m = 0.0
        self._highest_xy_m: tuple[float, float] = (0.0, 0.0)
        self._yaw_rad = 0.0
        self._last_press: PressPoint | None = None
        self.outcome = ""
        self.reason = ""
        self.episode_seed = 0
        #: the time charged so far this episode (the negated return)
        self._charged_s = 0.0
        #: a step returned terminated or truncated: the next must come after a reset
        self._done = False

    @property
    def failure_return(self) -> float:
        """What an episode that ends other than flat returns: -(N + 1) C (module docstring)."""
        return -(self.config.task.max_presses + 1) * self.step_bound_s

    def _new_episode(self) -> None:
        self.outcome = self.reason = ""
        self._last_press = None
        self._charged_s = 0.0
        self._done = False

    def _check_step(self, action: ArrayLike) -> None:
        """Refuse a step after the episode's end, and an action that names no press.

        Raises:
            ResetNeeded: the episode ended (Gymnasium's error for a step out of order).
            ValueError: the action is not three finite numbers.
        """
        if self._done:
            raise ResetNeeded(
                f"step() after the episode ended ({self.outcome}: {self.reason}); call reset() "
                "to start the next one"
            )
        a = np.asarray(action, dtype=np.float64)
        if a.size != 3 or not all(map(math.isfinite, a.ravel().tolist())):
            raise ValueError(
                f"action {a.tolist()} is not three finite numbers: (x, y, yaw) in [-1, 1]^3 "
                "name a press, NaN and inf name none"
            )

    def _reward(self, dt_s: float) -> tuple[float, bool, bool]:
        """The step's reward, terminated and truncated, once the step took ``dt_s``.

        A step is charged ``min(dt_s, C)``; the last step of an episode that did not end flat
        is charged what makes its return ``failure_return`` (the rest of the budget at C, and
        one C more): at least 2 C, as at most N - 1 steps came before it.
        """
        if self.outcome and self.outcome != "flat":
            reward = self.failure_return + self._charged_s
            self._charged_s = -self.failure_return
        else:
            charge = min(dt_s, self.step_bound_s)
            reward = -charge
            self._charged_s += charge
        terminated, truncated = self._ends()
        self._done = terminated or truncated
        return reward, terminated, truncated

    def _seed(self, seed: int | None) -> int:
        """The episode's dough seed: ``seed``, or the next draw of the env's generator."""
        super().reset(seed=seed)
        if seed is not None:
            return int(seed)
        return int(self.np_random.integers(2**32))

    def _obs(self) -> Obs:
        return {
            "height_map_m": np.clip(self._map, 0.0, self._top),
            "height_m": np.clip(np.array([self._height_m], np.float32), 0.0, self._top),
        }

    def _info(self, presses: int, scans: int, time_s: float) -> dict[str, Any]:
        # Gymnasium's API carries info as a dict; its keys are the ones in the module docstring
        return {
            "presses": presses,
            "scans": scans,
            "time_s": time_s,
            "outcome": self.outcome,
            "reason": self.reason,
            "height_m": self._height_m,
            "highest_xy_m": np.array(self._highest_xy_m, dtype=np.float64),
            "yaw_rad": self._yaw_rad,
            "seed": self.episode_seed,
        }

    def _ends(self) -> tuple[bool, bool]:
        """(terminated, truncated) for the current outcome."""
        if not self.outcome:
            return False, False
        truncated = self.outcome in TRUNCATING
        return not truncated, truncated

    def render(self) -> NDArray[np.uint8] | None:
        """The height map as an RGB image (viridis up to the tallest new dough; last press white).

        Returns:
            (``map_cells * 4``, ``map_cells * 4``, 3) uint8, row 0 at the board's -y (as the
            map; flip it for a picture with y up), or None without ``render_mode``.
        """
        if self.render_mode is None:
            return None
        from matplotlib import colormaps

        lut = (colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)
        level = np.clip(self._map / self.config.dough.peak_m[1], 0.0, 1.0)
        rgb = lut[(level * 255).astype(np.intp)]
        rgb[self._map <= 0.0] = 40  # bare board: dark grey
        if self._last_press is not None:
            m = self.mapping
            x, y = self._last_press.xy_m
            j = int((x - m.centre_xy_m[0]) / m.cell_m + m.n_cells / 2)
            i = int((y - m.centre_xy_m[1]) / m.cell_m + m.n_cells / 2)
            if 0 <= i < m.n_cells and 0 <= j < m.n_cells:
                rgb[i, j] = 255
        image: NDArray[np.uint8] = np.repeat(
            np.repeat(rgb, RENDER_SCALE, axis=0), RENDER_SCALE, axis=1
        )
        return image


class _EngineEnv(_DoughEnv):
    """An environment stepped through the loop's engine (``pinsa.loop.Flattening``).

    ``reset`` opens the station for the seed (``_open``), goes Home, calibrates and takes the
    first scan; each ``step`` is ``Flattening.press`` with the action as a one-press plan: the
    press (a refused target or a failed press handled as the loop does), Home, the next scan,
    the end rules. The observation and ``info`` come from the scan's measured state. Once the
    episode ends, ``episode`` holds the loop's ``Episode`` (strategy name ``gym``) and the
    station is closed; it is closed as well on the next ``reset``, on ``close`` and when a step
    raises. An episode that ends before its first press (the calibration fails) returns its
    outcome from the first ``step``, which then presses nothing.
    """

    def __init__(self, config: StationConfig, map_cells: int, render_mode: str | None) -> None:
        super().__init__(config, map_cells, render_mode)
        self._episode: Episode | None = None
        #: the run that ended, whose ``Episode`` the first read of ``episode`` builds
        self._ended: Flattening | None = None
        self._station: Station | None = None
        self._run: Flattening | None = None

    def _open(self, rng: np.random.Generator) -> Station:
        """The station for one episode, drawn from the seed's generator (not yet connected)."""
        raise NotImplementedError

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        """Open the station for the seed's dough, go Home, calibrate, take the first scan."""
        self.episode_seed = self._seed(seed)
        self._close_station()
        self._new_episode()
        self._episode = self._ended = None
        self._map[...] = 0.0
        self._height_m, self._highest_xy_m, self._yaw_rad = 0.0, (0.0, 0.0), 0.0
        rng = np.random.default_rng(self.episode_seed)
        station = self._open(rng)
        station.__enter__()
        self._station = station
        self._run = Flattening(station, self.config, rng, name="gym")
        self._stepped(self._run.begin)
        return self._obs(), self._run_info()

    def step(self, action: F32) -> tuple[Obs, SupportsFloat, bool, bool, dict[str, Any]]:
        """Press where the action says, go Home and scan: the loop's turn with one press.

        Raises:
            InputError: before the first ``reset``.
            ResetNeeded: after the episode ended.
            ValueError: an action that is not three finite numbers.
        """
        run = self._run
        if run is None:
            raise InputError("step before reset")
        self._check_step(action)
        t0 = run.station.clock.now_s()
        if not run.done:
            point = self.mapping.to_press(action)
            (x, y), (x0, x1, y0, y1) = point.xy_m, self.mapping.workspace_m
            if not (x0 <= x <= x1 and y0 <= y <= y1):  # inside, clipping returns the point as is
                point = clip_to_workspace(point, self.mapping.workspace_m)
            self._last_press = point
            self._stepped(lambda: run.press([point]))
        reward, terminated, truncated = self._reward(run.station.clock.now_s() - t0)
        return self._obs(), reward, terminated, truncated, self._run_info()

    def close(self) -> None:
        """Close the station (the arm left at Home)."""
        self._close_station()
        super().close()

    @property
    def episode(self) -> Episode | None:
        """The loop's ``Episode`` once the episode ended (None before, and after ``reset``).

        Built on the first read, not at the end: its footprint shape (``measured_shape``) costs
        about as much as three steps, and a training loop never reads it. Nothing it holds
        changes after the end (the closed station's clock stands still).
        """
        if self._episode is None and self._ended is not None:
            self._episode, self._ended = self._ended.finish(), None
        return self._episode

    @property
    def dough(self) -> Dough | None:
        """The simulator's dough of this episode (its ground truth; None before ``reset``)."""
        run = self._run
        return None if run is None else run.station.truth

    def _stepped(self, step: Callable[[], None]) -> None:
        """One engine step, then the observation; the station closed at the end or on a raise."""
        run = self._run
        assert run is not None
        try:
            step()
        except BaseException:
            self._close_station()
            raise
        if run.state is not None:
            self._observe(run.state)
        if run.done:
            assert run.outcome in OUTCOMES
            self.outcome, self.reason = run.outcome, run.reason
            self._ended = run
            self._close_station()

    def _observe(self, state: DoughState) -> None:
        m = self.mapping
        self._map = height_map(state.cloud.points_m, m.centre_xy_m, m.n_cells, m.cell_m).astype(
            np.float32
        )
        self._height_m = state.height_m
        self._highest_xy_m = state.highest_xy_m
        self._yaw_rad = state.yaw_rad

    def _close_station(self) -> None:
        if self._station is not None:
            station, self._station = self._station, None
            station.__exit__(None, None, None)

    def _run_info(self) -> dict[str, Any]:
        run = self._run
        assert run is not None
        return self._info(run.presses, len(run.scans), run.station.clock.now_s() - run.t0_s)


class DoughFlattenEnv(_EngineEnv):
    """The simulated station as an environment, one press per ``step`` (module docstring).

    Each ``step`` is one turn of ``run_episode``'s loop with the action as a one-press plan
    (``_EngineEnv``). With the ``paper`` profile the clock is the loop's to the bit; with
    ``measured`` the processing charged per scan is the perception's alone (the policy's
    thinking is not the station's). Each step is charged at most ``step_bound_s``
    (``station_step_bound_s`` of the station and timing profile).

    Args:
        station_path: a station TOML file (None: the shipped station).
        world: a named simulated world (``pinsa worlds``; None: the station file's).
        timing: ``paper`` or ``measured`` (``pinsa.sim.robot``).
        config: a station config instead of ``station_path``.
        max_presses: overrides ``[task] max_presses``.
        map_cells: height-map cells per side.
        render_mode: None or ``"rgb_array"``.

    Raises:
        ConfigError: not a simulated station (``pinsa.backends.factory.simulated``), a bad station
            file, or an unknown timing profile.
        InputError: an unknown world or a bad option.
    """

    def __init__(
        self,
        station_path: str | Path | None = None,
        world: str | None = None,
        timing: str = "paper",
        *,
        config: StationConfig | None = None,
        max_presses: int | None = None,
        map_cells: int = 64,
        render_mode: str | None = None,
    ) -> None:
        cfg = station_config(station_path, world, config, max_presses)
        if not simulated(cfg):
            raise ConfigError(
                f"{STATION_ENV_ID} runs a simulated station; [camera] backend is "
                f"{cfg.camera.backend!r} with [robot] backend {cfg.robot.backend!r}"
            )
        from pinsa.sim.robot import timing_profile

        timing_profile(cfg.robot, timing)  # an unknown profile fails here, not at reset
        super().__init__(cfg, map_cells, render_mode)
        self.timing = timing
        self.step_bound_s = station_step_bound_s(cfg, timing)

    def _open(self, rng: np.random.Generator) -> Station:
        return open_station(self.config, rng, timing=self.timing)


class DoughFlattenModelEnv(_EngineEnv):
    """The model station as an environment: no camera, the true field observed.

    The same engine as ``DoughFlattenEnv`` on the camera-free model station
    (``pinsa.sim.model``: ``[camera] backend = "model"``, ``[robot] backend = "model"``):
    ``reset(seed=s)`` draws the dough ``pinsa run --seed s`` presses (the station's generator
    spawns, then ``new_dough``; ``[faults]`` are left out: a ``dough_pushed`` fault widens the
    station's grid, so its doughs differ); each ``step`` presses the model at the action's
    point and yaw, then scans the true field, which ``pinsa.perception.field`` measures as the
    station's perception measures a cloud (H, the highest point, the spine); the end rules are
    the loop's (``pinsa.task.Task``'s, a dough at the ROI's side, ``[task] max_press_failures``
    presses the grid cannot hold). A step takes ``press_s + scan_s`` (``step_bound_s``), one
    whose failed press ends the episode ``press_s``.

    Args:
        station_path: a station TOML file (None: the shipped station).
        world: a named simulated world (``pinsa worlds``; None: the station file's).
        timing: ``paper`` (the only profile with fixed per-press and per-scan times).
        config: a station config instead of ``station_path``.
        max_presses: overrides ``[task] max_presses``.
        map_cells: height-map cells per side.
        render_mode: None or ``"rgb_array"``.
        press_s: the time charged per press (default: the paper profile's 3.51 s).
        scan_s: the time charged per scan (default: the paper profile's 4.39 s).

    Raises:
        ConfigError: an unknown timing profile or a bad station file.
        InputError: an unknown world or a bad option.
    """

    def __init__(
        self,
        station_path: str | Path | None = None,
        world: str | None = None,
        timing: str = "paper",
        *,
        config: StationConfig | None = None,
        max_presses: int | None = None,
        map_cells: int = 64,
        render_mode: str | None = None,
        press_s: float = PAPER_PRESS_S,
        scan_s: float = PAPER_SCAN_S,
    ) -> None:
        if timing != MODEL_TIMING:
            raise ConfigError(
                f"timing profile {timing!r}: the model env charges fixed times per press and "
                "scan, which only the 'paper' profile has (pass press_s and scan_s to change them)"
            )
        if not (math.isfinite(press_s) and math.isfinite(scan_s) and press_s >= 0 and scan_s >= 0):
            raise InputError(f"press_s and scan_s must be finite and >= 0, got {press_s}, {scan_s}")
        if press_s + scan_s <= 0:
            # C = 0 charges nothing, so a failure could not return less than a flat episode
            raise InputError("press_s + scan_s must be > 0: the reward is the time a step takes")
        cfg = model_station(station_config(station_path, world, config, max_presses))
        super().__init__(cfg, map_cells, render_mode)
        self.timing = timing
        self.press_s, self.scan_s = float(press_s), float(scan_s)
        self.step_bound_s = self.press_s + self.scan_s

    def _open(self, rng: np.random.Generator) -> Station:
        return build_model_station(
            self.config, rng, self.timing, press_s=self.press_s, scan_s=self.scan_s
        )


#: The numeric keys of ``info`` (module docstring) and their batched dtypes: those Gymnasium's
#: vector envs give them (an ``int`` is int64, a ``float`` float64), after the env axis the shape
#: of one env's value. ``outcome`` and ``reason`` are strings: object arrays.
INFO_FIELDS: dict[str, tuple[type[np.generic], tuple[int, ...]]] = {
    "presses": (np.int64, ()),
    "scans": (np.int64, ()),
    "time_s": (np.float64, ()),
    "height_m": (np.float64, ()),
    "highest_xy_m": (np.float64, (2,)),
    "yaw_rad": (np.float64, ()),
    "seed": (np.int64, ()),
}
#: ``info``'s keys in the single env's order (``_DoughEnv._info``), which Gymnasium's batch keeps
INFO_KEYS = (
    "presses",
    "scans",
    "time_s",
    "outcome",
    "reason",
    "height_m",
    "highest_xy_m",
    "yaw_rad",
    "seed",
)


def _batch_fields(map_cells: int) -> dict[str, tuple[type[np.generic], tuple[int, ...]]]:
    """Every number a batch step reads or writes, per env: action, observation, step, info."""
    return {
        "action": (np.float64, (3,)),
        "obs:height_map_m": (np.float32, (map_cells, map_cells)),
        "obs:height_m": (np.float32, (1,)),
        "reward": (np.float64, ()),
        "terminated": (np.bool_, ()),
        "truncated": (np.bool_, ()),
        **{f"info:{key}": spec for key, spec in INFO_FIELDS.items()},
    }


#: ``info``'s strings, ``(outcome, reason)``, of the envs whose are not both empty, by row: all
#: a batch step returns besides its arrays (most steps: nothing)
Strings = dict[int, tuple[str, str]]


class _Batch:
    """Model envs stepped in turn, their results written into batch arrays (one row each).

    Gymnasium's ``NEXT_STEP`` autoreset, as ``SyncVectorEnv`` does it: the step after an env's
    episode ended resets it (``reset()``, no seed: the env draws the next one) instead of
    stepping, with reward 0 and neither terminated nor truncated. The arrays are this
    process's, or a worker's rows of the shared ones.
    """

    def __init__(self, envs: list[DoughFlattenModelEnv], arrays: dict[str, NDArray[Any]]) -> None:
        self.envs, self.arrays = envs, arrays
        self.autoreset = [False] * len(envs)

    def reset(
        self, seeds: list[int | None], options: dict[str, Any] | None, mask: list[bool] | None
    ) -> Strings:
        strings: Strings = {}
        for i, env in enumerate(self.envs):
            if mask is None or mask[i]:
                obs, info = env.reset(seed=seeds[i], options=options)
                self.arrays["terminated"][i] = self.arrays["truncated"][i] = False
                self.autoreset[i] = False
                self._put(i, obs, info, strings)
        return strings

    def step(self, actions: NDArray[np.float64] | None = None) -> Strings:
        """Step (or autoreset) every env; ``actions`` None: the rows of the ``action`` array."""
        a = self.arrays
        rows = a["action"] if actions is None else actions
        strings: Strings = {}
        for i, env in enumerate(self.envs):
            reward: SupportsFloat
            if self.autoreset[i]:
                obs, info = env.reset()
                reward, terminated, truncated = 0.0, False, False
            else:
                obs, reward, terminated, truncated, info = env.step(rows[i])
            a["reward"][i], a["terminated"][i], a["truncated"][i] = reward, terminated, truncated
            self.autoreset[i] = terminated or truncated
            self._put(i, obs, info, strings)
        return strings

    def get_attr(self, name: str) -> list[Any]:
        return [getattr(env, name) for env in self.envs]

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _put(self, i: int, obs: Obs, info: dict[str, Any], strings: Strings) -> None:
        a = self.arrays
        a["obs:height_map_m"][i] = obs["height_map_m"]
        a["obs:height_m"][i] = obs["height_m"]
        for key in INFO_FIELDS:
            a[f"info:{key}"][i] = info[key]
        if info["outcome"] or info["reason"]:
            strings[i] = (info["outcome"], info["reason"])


def _batch_worker(
    pipe: Connection,
    parent_pipe: Connection,
    env_kwargs: dict[str, Any],
    buffers: dict[str, Any],
    num_envs: int,
    rows: tuple[int, int],
) -> None:
    """A worker process of ``DoughFlattenModelVectorEnv``: its rows' envs, stepped on request.

    Answers each request ``(command, args)`` with ``(True, result)`` or ``(False, exception)``
    (the worker's traceback added to it as a note); ``close`` closes the envs and ends it.
    """
    parent_pipe.close()
    first, stop = rows
    arrays = {
        name: _view(buffers[name], dtype, (num_envs, *shape))[first:stop]
        for name, (dtype, shape) in _batch_fields(env_kwargs.get("map_cells", 64)).items()
    }
    batch = _Batch([DoughFlattenModelEnv(**env_kwargs) for _ in range(stop - first)], arrays)
    commands: dict[str, Callable[..., Any]] = {
        "reset": batch.reset,
        "step": batch.step,
        "get_attr": batch.get_attr,
    }
    while True:
        try:
            command, args = pipe.recv()
            if command == "close":
                batch.close()
                pipe.send((True, None))
                return
            try:
                pipe.send((True, commands[command](*args)))
            except Exception as exc:  # the caller re-raises it, as a step in its process would
                exc.add_note(f"in worker process {os.getpid()} (envs {first} to {stop - 1}):")
                exc.add_note(traceback.format_exc())
                try:
                    pipe.send((False, exc))
                except Exception:  # the exception does not pickle: its text does
                    pipe.send((False, RuntimeError(f"{type(exc).__name__}: {exc}")))
        except (EOFError, KeyboardInterrupt):  # the parent went away, or Ctrl-C reached us too
            return


def _view(buffer: Any, dtype: type[np.generic], shape: tuple[int, ...]) -> NDArray[Any]:
    """A numpy array over a shared buffer."""
    return np.frombuffer(buffer, dtype=dtype, count=math.prod(shape)).reshape(shape)


class DoughFlattenModelVectorEnv(VectorEnv[dict[str, NDArray[Any]], NDArray[Any], NDArray[Any]]):
    """``num_envs`` model envs as one batch: in this process, or split over worker processes.

    The ``vector_entry_point`` of ``pinsa/DoughFlattenModel-v0``: ``gymnasium.make_vec(MODEL_ENV_ID,
    num_envs=N)`` (or ``vectorization_mode="vector_entry_point"``) builds it. Env by env it
    returns what ``SyncVectorEnv`` and ``AsyncVectorEnv`` over the single env return: the same
    observations, rewards, ends and ``info`` (its keys batched as Gymnasium batches them, each
    with its ``_key`` mask), and the same ``NEXT_STEP`` autoreset (the only mode it has);
    ``reset(seed=s)`` seeds env i with ``s + i``. What it saves is their per-env overhead: one
    request per worker and step, not one per env, the actions, observations and numbers passed
    through shared arrays, only ``info``'s strings through a pipe, and only where not empty.

    With ``workers=0`` the envs step in turn in this process; with ``workers=W`` each of W
    processes steps its share of them (contiguous rows, as even as it gets). A step that raises
    in a worker raises here, with the worker's traceback as a note; as with Gymnasium's, the
    envs before it have stepped and those after it have not: reset the batch.

    In one process it is as fast as ``SyncVectorEnv`` (the env's step is most of the time). On
    two cores, two workers of four envs each step about 1.5 times as many envs a second as one
    env on one core, and more than ``AsyncVectorEnv``, whose per-env requests, and processes
    beyond the cores, cost more than they parallelise (``benchmarks/bench_gym.py``).

    Args:
        num_envs: how many envs.
        workers: processes to step them in (0: this one).
        context: the ``multiprocessing`` start method (None: the platform's default).
        autoreset_mode: ``NEXT_STEP``, the only one the batch has (Gymnasium's default).
        **env_kwargs: the model env's arguments (``DoughFlattenModelEnv``), the same for all;
            ``render_mode`` is not one (render through ``vectorization_mode="sync"``).

    Raises:
        ConfigError, InputError: what the model env raises for its arguments; a bad
            ``num_envs`` or ``workers``.

    Example:
        >>> import gymnasium
        >>> envs = gymnasium.make_vec(MODEL_ENV_ID, num_envs=2)
        >>> obs, info = envs.reset(seed=0)
        >>> obs["height_map_m"].shape, info["seed"].tolist()
        ((2, 64, 64), [0, 1])
        >>> policy = GreedyPolicy(envs.get_attr("mapping")[0])
        >>> obs, reward, terminated, truncated, info = envs.step(policy(obs, info))
        >>> reward.round(2).tolist(), info["presses"].tolist()
        ([-7.9, -7.9], [1, 1])
        >>> envs.close()
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        workers: int = 0,
        context: str | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        self._processes: list[BaseProcess] = []
        self._pipes: list[Connection] = []
        if AutoresetMode(autoreset_mode) != AutoresetMode.NEXT_STEP:
            raise InputError(
                f"autoreset_mode {AutoresetMode(autoreset_mode).value!r}: the batch autoresets "
                "on the next step only; for another mode use vectorization_mode='sync' or "
                "'async' with vector_kwargs={'autoreset_mode': ...}"
            )
        for name, value, low in (("num_envs", num_envs, 1), ("workers", workers, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
        if workers > num_envs:
            raise InputError(f"workers ({workers}) must be at most num_envs ({num_envs})")
        if env_kwargs.get("render_mode") is not None:
            raise InputError(
                "the batch does not render: make it with vectorization_mode='sync' to render"
            )
        first = DoughFlattenModelEnv(**env_kwargs)  # bad arguments fail here, in this process
        super().__init__()
        self.num_envs = num_envs
        self.workers = workers
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.action_space = batch_space(first.action_space, num_envs)
        self.metadata = {**first.metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}
        self.autoreset_mode = AutoresetMode.NEXT_STEP
        self.render_mode = None
        self._obs_keys = sorted(first._obs())  # as a Dict space orders them
        fields = _batch_fields(first.mapping.n_cells)
        self._rows: list[tuple[int, int]] = []
        self._batch: _Batch | None = None
        if workers == 0:
            self._arrays = {
                name: np.zeros((num_envs, *shape), dtype) for name, (dtype, shape) in fields.items()
            }
            envs = [first, *(DoughFlattenModelEnv(**env_kwargs) for _ in range(num_envs - 1))]
            self._batch = _Batch(envs, self._arrays)
            return
        ctx: Any = multiprocessing.get_context(context)  # typeshed's BaseContext lacks Process
        buffers = {
            name: ctx.RawArray("b", num_envs * math.prod(shape) * np.dtype(dtype).itemsize)
            for name, (dtype, shape) in fields.items()
        }
        self._arrays = {
            name: _view(buffers[name], dtype, (num_envs, *shape))
            for name, (dtype, shape) in fields.items()
        }
        bounds = np.linspace(0, num_envs, workers + 1).round().astype(int).tolist()
        try:
            for rows in itertools.pairwise(bounds):
                parent, child = ctx.Pipe()
                process = ctx.Process(
                    target=_batch_worker,
                    name=f"pinsa-batch-{len(self._processes)}",
                    args=(child, parent, env_kwargs, buffers, num_envs, rows),
                    daemon=True,
                )
                process.start()
                child.close()
                self._processes.append(process)
                self._pipes.append(parent)
                self._rows.append(rows)
        except BaseException:
            self._terminate()
            raise

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``), as ``SyncVectorEnv`` does.

        Args:
            seed: None (each env draws its own), an int s (env i gets s + i), or one per env.
            options: passed to each env's ``reset``; ``reset_mask`` (a bool array, one per env)
                resets only those envs: the others keep their observation and are left out of
                ``info`` (their ``_key`` masks False).

        Raises:
            InputError: a seed list or a mask of the wrong length.
        """
        n = self.num_envs
        seeds: list[int | None]
        if isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = [None] * n if seed is None else list(seed)
        if len(seeds) != n:
            raise InputError(f"{len(seeds)} seeds for {n} envs")
        mask: list[bool] | None = None
        if options is not None and "reset_mask" in options:
            options = dict(options)  # Gymnasium pops it from the caller's dict; this copies
            m = np.asarray(options.pop("reset_mask"))
            if m.dtype != np.bool_ or m.shape != (n,) or not m.any():
                raise InputError(f"reset_mask must be {n} bools, one True at least; got {m!r}")
            mask = m.tolist()
        if self._batch is not None:
            strings = self._batch.reset(seeds, options, mask)
        else:
            strings = self._ask(
                "reset", lambda i, j: (seeds[i:j], options, None if mask is None else mask[i:j])
            )
        return self._observation(), self._info(strings, mask)

    def step(
        self, actions: ArrayLike
    ) -> tuple[dict[str, NDArray[Any]], NDArray[Any], NDArray[Any], NDArray[Any], dict[str, Any]]:
        """Step every env with its row of ``actions`` (an env whose episode ended resets).

        Each row reaches its env as float64, what the env makes of any action
        (``PressMapping.to_press``).

        Raises:
            ValueError: not three numbers per env, or what an env's ``step`` raises.
        """
        n = self.num_envs
        a = np.asarray(actions, dtype=np.float64)
        if a.ndim == 0 or len(a) != n or a.size != 3 * n:
            raise ValueError(f"{n} actions of three numbers expected, got shape {a.shape}")
        if self._batch is not None:
            strings = self._batch.step(a.reshape(n, 3))
        else:
            self._arrays["action"][...] = a.reshape(n, 3)
            strings = self._ask("step", lambda i, j: ())
        arrays = self._arrays
        return (
            self._observation(),
            arrays["reward"].copy(),
            arrays["terminated"].copy(),
            arrays["truncated"].copy(),
            self._info(strings, None),
        )

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Each env's attribute ``name`` (from its worker, pickled, with ``workers``)."""
        if self._batch is not None:
            return tuple(self._batch.get_attr(name))
        return tuple(self._ask("get_attr", lambda i, j: (name,)))

    def close_extras(self, **kwargs: Any) -> None:
        """Close the envs and end the workers."""
        if self._batch is not None:
            self._batch.close()
            self._batch = None
        try:
            for pipe in self._pipes:
                pipe.send(("close", ()))
            for pipe in self._pipes:
                if pipe.poll(10.0):
                    pipe.recv()
        except (OSError, EOFError):
            pass
        finally:
            self._terminate()

    def __del__(self) -> None:
        if not getattr(self, "closed", True):
            self._terminate()

    def _terminate(self) -> None:
        for pipe in self._pipes:
            pipe.close()
        for process in self._processes:
            process.join(timeout=1.0)
            if process.is_alive():
                process.terminate()
        self._pipes, self._processes = [], []

    def _ask(self, command: str, args: Callable[[int, int], tuple[Any, ...]]) -> Any:
        """Send every worker ``command`` with its rows' ``args``; their answers, joined.

        Raises:
            The first exception a worker answered with (once every worker answered, so that
            each pipe is ready for the next request); RuntimeError when a worker is gone.
        """
        if self.closed or not self._pipes:
            raise RuntimeError(f"{command}() on a closed {type(self).__name__}")
        try:
            for pipe, (i, j) in zip(self._pipes, self._rows, strict=True):
                pipe.send((command, args(i, j)))
            answers = [pipe.recv() for pipe in self._pipes]
        except (OSError, EOFError) as exc:
            self._terminate()
            self.closed = True
            raise RuntimeError(f"a worker of {type(self).__name__} is gone: {exc!r}") from exc
        for ok, value in answers:
            if not ok:
                raise value
        if command == "get_attr":
            return [v for _, values in answers for v in values]
        return {
            first + row: s
            for (first, _), (_, strings) in zip(self._rows, answers, strict=True)
            for row, s in strings.items()
        }

    def _observation(self) -> dict[str, NDArray[Any]]:
        # in the space's order (a Dict space sorts its keys), as Gymnasium's batches come
        return {key: self._arrays[f"obs:{key}"].copy() for key in self._obs_keys}

    def _info(self, strings: Strings, mask: list[bool] | None) -> dict[str, Any]:
        """The batched ``info`` as Gymnasium batches it: masked-out envs 0 (None for strings)."""
        n = self.num_envs
        have = np.ones(n, np.bool_) if mask is None else np.array(mask)
        info: dict[str, Any] = {}
        for key in INFO_KEYS:
            if key in INFO_FIELDS:
                value = self._arrays[f"info:{key}"].copy()
                if mask is not None:
                    value[~have] = 0
            else:
                value = np.full(n, "", dtype=object)
                value[~have] = None
                column = 0 if key == "outcome" else 1
                for row, pair in strings.items():
                    value[row] = pair[column]
            info[key], info[f"_{key}"] = value, have.copy()
        return info


def register_envs() -> None:
    """Register both environments with Gymnasium (done on import; a second call changes nothing)."""
    if STATION_ENV_ID not in gymnasium.registry:
        gymnasium.register(STATION_ENV_ID, entry_point="pinsa.gym:DoughFlattenEnv")
    if MODEL_ENV_ID not in gymnasium.registry:
        gymnasium.register(
            MODEL_ENV_ID,
            entry_point="pinsa.gym:DoughFlattenModelEnv",
            vector_entry_point="pinsa.gym:DoughFlattenModelVectorEnv",
        )


register_envs()

__all__ = [
    "MODEL_ENV_ID",
    "STATION_ENV_ID",
    "DoughFlattenEnv",
    "DoughFlattenModelEnv",
    "DoughFlattenModelVectorEnv",
    "GreedyPolicy",
    "PressMapping",
    "register_envs",
    "station_config",
]
