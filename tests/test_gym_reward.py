"""pinsa.gym's reward never pays for failing; bad actions and steps out of order are refused."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import pinsa.gym as pg  # noqa: E402
from pinsa.config import StationConfig  # noqa: E402
from pinsa.dough.world import HEIGHTFIELD_WORLDS  # noqa: E402
from pinsa.errors import InputError  # noqa: E402

BASE = StationConfig()
# the fast renderer: the same loop and perception, a quarter of the rendering time
FAST = BASE.replace(camera=dataclasses.replace(BASE.camera, renderer="fast"))
#: a workspace corner: the shipped doughs never reach it, so a press there meets empty board
AIR = np.array([-1.0, -1.0, 0.0], np.float32)


def _config(base: StationConfig = BASE, **task: object) -> StationConfig:
    return base.replace(task=dataclasses.replace(base.task, **task))


def _policies(env, seed: int) -> dict:
    rng = np.random.default_rng(1000 + seed)
    return {
        "greedy": pg.GreedyPolicy(env.unwrapped.mapping),
        "random": lambda obs, info: rng.uniform(-1.0, 1.0, 3).astype(np.float32),
        "air": lambda obs, info: AIR,
    }


def _episode(env, policy, seed: int) -> tuple[float, dict]:
    obs, info = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        total += float(reward)
        if terminated or truncated:
            return total, info


def _episodes(env, seeds) -> list[tuple[str, float, dict]]:
    """(policy, return, last info) of Greedy, random and air on each seed."""
    return [
        (name, *_episode(env, policy, seed))
        for seed in seeds
        for name, policy in _policies(env, seed).items()
    ]


def _check_failing_never_pays(env, episodes) -> set[str]:
    """Every flat return above every other (the bound of pinsa.gym); the others' outcomes."""
    flat = [ret for _, ret, info in episodes if info["outcome"] == "flat"]
    other = [ret for _, ret, info in episodes if info["outcome"] != "flat"]
    assert flat and other
    assert min(flat) > max(other), (sorted(flat), sorted(other))
    # the module docstring's -N C <= return(flat) (to rounding), -(N + 1) C for the others
    n, c = env.config.task.max_presses, env.step_bound_s
    assert min(flat) >= -n * c - 1e-9
    assert other == pytest.approx([-(n + 1) * c] * len(other))
    assert env.failure_return == pytest.approx(-(n + 1) * c)
    return {info["outcome"] for _, _, info in episodes if info["outcome"] != "flat"}


@pytest.mark.parametrize("world", HEIGHTFIELD_WORLDS)
def test_model_env_flat_episodes_return_more_than_any_other(world):
    # Greedy flattens; random presses and pressing air stall. Before, the stall returned -87 s
    # and Greedy -118 to -577 s.
    env = pg.DoughFlattenModelEnv(world=world)
    episodes = _episodes(env, range(4))
    assert "stalled" in _check_failing_never_pays(env, episodes)
    assert env.step_bound_s == pg.PAPER_PRESS_S + pg.PAPER_SCAN_S
    # a budget one press short of Greedy's longest flat episode cuts that one off, the others
    # stay flat: a truncation at the budget is charged as a failure
    longest = max(info["presses"] for _, _, info in episodes if info["outcome"] == "flat")
    cut = pg.DoughFlattenModelEnv(world=world, max_presses=longest - 1)
    assert "max_presses" in _check_failing_never_pays(cut, _episodes(cut, range(4)))


def test_model_env_charges_every_step_its_time_and_the_last_failing_one_the_budget():
    env = pg.DoughFlattenModelEnv(config=_config(stall_scans=4, max_presses=10))
    env.reset(seed=0)
    rewards = [env.step(AIR)[1] for _ in range(3)]  # stalled after the third press
    c = pg.PAPER_PRESS_S + pg.PAPER_SCAN_S
    assert rewards[:2] == pytest.approx([-c, -c], rel=1e-12)  # the clock's difference, rounded
    # the rest of the budget (10 - 3 presses) at C, and one C more, on top of its own C
    assert rewards[2] == pytest.approx(-(1 + 7 + 1) * c)
    assert sum(rewards) == pytest.approx(-11 * c)


def test_model_env_needs_a_step_to_cost_something():
    with pytest.raises(InputError, match="press_s \\+ scan_s must be > 0"):
        pg.DoughFlattenModelEnv(press_s=0.0, scan_s=0.0)
    assert pg.DoughFlattenModelEnv(press_s=0.0, scan_s=1.0).step_bound_s == 1.0


def test_the_station_bound_follows_the_station_and_timing():
    # the shipped station's steps take 7.5-9 s (paper timing): the bound charges them as they are;
    # the greedy test of test_gym.py checks that its rewards add up to the clock
    c = pg.station_step_bound_s(BASE)
    assert 10.0 < c < 60.0
    assert pg.station_step_bound_s(BASE, "measured") < c  # the A0509's full speed
    fewer = _config(capture_retries=0, confirm_frames=0)
    assert pg.station_step_bound_s(fewer) < c


@pytest.mark.slow
def test_station_env_flat_episodes_return_more_than_any_other(need_gl):
    # H_th at 44.5 mm: Greedy flattens these doughs (46.8 and 47.9 mm) in a few presses; a
    # window of 4 scans stalls air after 3. Before, a stall returned -24 s, Greedy -25 and -47 s.
    cfg = _config(FAST, height_threshold_m=0.0445, stall_scans=4, max_presses=6)
    env = pg.DoughFlattenEnv(config=cfg)
    assert "stalled" in _check_failing_never_pays(env, _episodes(env, range(2)))
    assert env.step_bound_s == pg.station_step_bound_s(cfg)


def _nan_actions() -> list[np.ndarray]:
    return [
        np.array([math.nan, 0.0, 0.0], np.float32),
        np.array([0.0, math.inf, 0.0], np.float32),
        np.array([0.0, 0.0, -math.inf], np.float64),
    ]


def _check_bad_actions(env) -> None:
    env.reset(seed=0)
    for action in _nan_actions():
        with pytest.raises(ValueError, match="not three finite numbers") as caught:
            env.step(action)
        assert str(action.tolist()) in str(caught.value)  # it names the action
    assert env.unwrapped.step(np.zeros(3, np.float32))[4]["presses"] == 1  # nothing was pressed


def test_model_env_refuses_a_nan_action():
    _check_bad_actions(pg.DoughFlattenModelEnv())


@pytest.mark.slow
def test_station_env_refuses_a_nan_action(need_gl):
    _check_bad_actions(pg.DoughFlattenEnv(config=FAST))


def _refusal_after_the_end(env) -> str:
    """The ResetNeeded message of a step after a one-press episode; then reset works again."""
    env.reset(seed=0)
    *_, terminated, truncated, info = env.step(AIR)
    assert (terminated, truncated, info["outcome"]) == (False, True, "max_presses")
    with pytest.raises(gymnasium.error.ResetNeeded) as caught:
        env.step(AIR)
    with pytest.raises(gymnasium.error.ResetNeeded):  # still refused, nothing changed
        env.step(AIR)
    assert env.reset(seed=1)[1]["presses"] == 0
    assert env.step(AIR)[4]["presses"] == 1
    return str(caught.value)


@pytest.mark.slow
def test_both_envs_refuse_a_step_after_the_end_alike(need_gl):
    model = _refusal_after_the_end(pg.DoughFlattenModelEnv(max_presses=1))
    station = _refusal_after_the_end(pg.DoughFlattenEnv(config=FAST, max_presses=1))
    assert model == station
    assert "after the episode ended (max_presses: press budget of 1 spent)" in model
    assert "reset()" in model


def test_model_env_refuses_a_step_after_the_end_through_make():
    env = gymnasium.make(pg.MODEL_ENV_ID, max_presses=1)
    message = _refusal_after_the_end(env)
    assert message.startswith("step() after the episode ended (max_presses")


@pytest.mark.slow
def test_both_envs_say_why_a_dough_at_the_rois_side_ends_alike(need_gl):
    # an ROI whose x_max side cuts through the dough: both end at the first scan, aborted
    perception = dataclasses.replace(FAST.perception, roi_m=(-0.22, 0.07, -0.22, 0.22, -0.03, 0.15))
    cfg = FAST.replace(perception=perception)
    envs = (pg.DoughFlattenModelEnv(config=cfg), pg.DoughFlattenEnv(config=cfg))
    steps = []
    for env in envs:
        env.reset(seed=0)
        steps.append(env.step(AIR))
    (_, _, *ends_model, model), (_, _, *ends_station, station) = steps
    assert (model["outcome"], model["reason"]) == (station["outcome"], station["reason"])
    assert model["outcome"] == "aborted" and "ROI's side at x = +0.070 m" in model["reason"]
    assert ends_model == ends_station == [True, False]  # at the first scan, before any press
    assert model["presses"] == station["presses"] == 0
    for env, (_, reward, *_) in zip(envs, steps, strict=True):
        assert reward == pytest.approx(env.failure_return)


def _failing_press(dough) -> None:
    def press(xy_m, yaw_rad):
        raise InputError("the grid cannot hold this press")

    dough.press = press


@pytest.mark.slow
@pytest.mark.parametrize("allowed", [1, 2])
def test_both_envs_say_why_a_press_the_grid_cannot_hold_ends_alike(need_gl, allowed):
    cfg = _config(FAST, max_press_failures=allowed)
    ends = []
    for env in (pg.DoughFlattenModelEnv(config=cfg), pg.DoughFlattenEnv(config=cfg)):
        env.reset(seed=0)
        _failing_press(
            env.dough if isinstance(env, pg.DoughFlattenModelEnv) else env._station.truth
        )
        steps = [env.step(AIR) for _ in range(allowed)]
        # a failure the budget allows scans afresh, as the loop does
        assert [s[2] for s in steps] == [False] * (allowed - 1) + [True]
        info = steps[-1][4]
        assert (info["presses"], info["scans"]) == (allowed, allowed)
        ends.append((info["outcome"], info["reason"]))
    assert ends[0] == ends[1]
    assert ends[0] == (
        "aborted",
        f"press failed ({allowed} of {allowed} allowed): sim: the grid cannot hold this press",
    )
