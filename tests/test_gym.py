"""pinsa.gym: the Gymnasium API, seeding, end rules, and Greedy as a policy equals ``pinsa run``."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import pinsa.gym as pg  # noqa: E402
from pinsa.config import StationConfig  # noqa: E402

# the fast renderer: the same loop and perception, a quarter of the rendering time
FAST = StationConfig().replace(camera=dataclasses.replace(StationConfig().camera, renderer="fast"))


def _task(**changes):
    cfg = StationConfig()
    return cfg.replace(task=dataclasses.replace(cfg.task, **changes))


def _run_greedy(env, seed):
    policy = pg.GreedyPolicy(env.unwrapped.mapping)
    obs, info = env.reset(seed=seed)
    first_info, rewards = info, []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        rewards.append(float(reward))
        if terminated or truncated:
            return first_info, info, rewards, terminated, truncated


def test_import_pinsa_does_not_need_gymnasium():
    code = "import sys, pinsa, pinsa.cli, pinsa.loop; print('gymnasium' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_both_envs_are_registered():
    assert pg.STATION_ENV_ID in gymnasium.registry
    assert pg.MODEL_ENV_ID in gymnasium.registry
    pg.register_envs()  # a second registration is a no-op


def test_model_env_passes_the_env_checker():
    env = gymnasium.make(pg.MODEL_ENV_ID, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


@pytest.mark.slow
def test_station_env_passes_the_env_checker(need_gl):
    env = gymnasium.make(pg.STATION_ENV_ID, config=FAST, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def test_spaces_and_the_action_mapping():
    env = pg.DoughFlattenModelEnv(map_cells=32)
    assert env.observation_space["height_map_m"].shape == (32, 32)
    assert env.observation_space["height_map_m"].dtype == np.float32
    assert env.action_space.shape == (3,)
    m = env.mapping
    x0, x1, y0, y1 = StationConfig().board.workspace_m
    assert m.to_press([-1, -1, -1]).xy_m == (x0, y0)
    assert m.to_press([1, 1, 0]).xy_m == (x1, y1)
    assert m.to_press([0, 0, 1]).yaw_rad == pytest.approx(math.pi)
    assert m.to_press([5, -5, 0]).xy_m == (x1, y0)  # clipped into the box
    xy, yaw = np.array([[0.013, -0.071], [0.5, 0.0]]), np.array([0.4, -1.2])
    a = m.to_action(xy, yaw)
    assert a.shape == (2, 3) and a.dtype == np.float32
    back = m.to_press(a[0])
    assert back.xy_m == pytest.approx(tuple(xy[0]), abs=1e-7)
    assert back.yaw_rad == pytest.approx(0.4, abs=1e-6)
    assert m.to_press(a[1]).xy_m[0] == x1  # off the workspace: clipped as safe_plan clips


def test_model_env_seeding_is_deterministic():
    a, b = pg.DoughFlattenModelEnv(), pg.DoughFlattenModelEnv()
    obs_a, info_a = a.reset(seed=5)
    obs_b, info_b = b.reset(seed=5)
    assert info_a["seed"] == info_b["seed"] == 5
    np.testing.assert_array_equal(obs_a["height_map_m"], obs_b["height_map_m"])
    action = np.array([0.1, -0.2, 0.3], np.float32)
    step_a, step_b = a.step(action), b.step(action)
    np.testing.assert_array_equal(step_a[0]["height_map_m"], step_b[0]["height_map_m"])
    assert step_a[1:4] == step_b[1:4]
    # reset() without a seed draws the next episode's seed from the seeded generator
    assert a.reset()[1]["seed"] == b.reset()[1]["seed"]
    other = pg.DoughFlattenModelEnv().reset(seed=6)[0]
    assert not np.array_equal(other["height_map_m"], obs_a["height_map_m"])


@pytest.mark.parametrize("world", [None, "creep"])
def test_model_env_dough_is_the_station_dough_of_the_seed(world):
    from pinsa.backends.factory import open_station
    from pinsa.config import with_options

    env = pg.DoughFlattenModelEnv(world=world)
    env.reset(seed=3)
    station = open_station(with_options(StationConfig(), world), np.random.default_rng(3))
    np.testing.assert_array_equal(env.dough.h_m, station.truth.h_m)


def test_model_env_greedy_ends_flat_and_rewards_the_paper_times():
    env = pg.DoughFlattenModelEnv()
    first, last, rewards, terminated, truncated = _run_greedy(env, seed=0)
    assert (terminated, truncated) == (True, False)
    assert last["outcome"] == "flat" and last["height_m"] <= 0.025
    assert 15 <= last["presses"] <= 50
    assert last["scans"] == last["presses"] + 1
    # each step's charge is the model station's clock difference: press + scan, to rounding
    assert rewards == pytest.approx(
        [-(pg.PAPER_PRESS_S + pg.PAPER_SCAN_S)] * last["presses"], rel=1e-12
    )
    assert max(rewards) >= -(pg.PAPER_PRESS_S + pg.PAPER_SCAN_S)  # never more than C a step
    assert last["time_s"] == pytest.approx(first["time_s"] - sum(rewards))
    # after the end a step is refused (it used to press nothing and return 0)
    with pytest.raises(gymnasium.error.ResetNeeded, match="after the episode ended"):
        env.step(env.action_space.sample())


def test_the_paper_times_are_table1s_fit():
    from pinsa.sim.robot import table1_fit

    a, b = table1_fit()
    assert round(a, 2) == pg.PAPER_PRESS_S
    assert round(b, 2) == pg.PAPER_SCAN_S


def test_truncated_at_the_press_limit():
    env = pg.DoughFlattenModelEnv(config=_task(max_presses=3))
    env.reset(seed=1)
    corner = np.array([-1.0, -1.0, 0.0], np.float32)  # off the dough
    for _ in range(2):
        assert env.step(corner)[2:4] == (False, False)
    _, _, terminated, truncated, info = env.step(corner)
    assert (terminated, truncated) == (False, True)
    assert (info["outcome"], info["presses"]) == ("max_presses", 3)


def test_truncated_when_stalled():
    env = pg.DoughFlattenModelEnv(config=_task(stall_scans=4))
    env.reset(seed=1)
    corner = np.array([1.0, 1.0, 0.0], np.float32)
    steps = [env.step(corner) for _ in range(3)]
    assert [s[2:4] for s in steps] == [(False, False), (False, False), (False, True)]
    assert steps[-1][4]["outcome"] == "stalled"


def test_render_draws_the_height_map():
    env = pg.DoughFlattenModelEnv(render_mode="rgb_array", map_cells=48)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48 * pg.RENDER_SCALE, 48 * pg.RENDER_SCALE, 3)
    assert frame.dtype == np.uint8 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
    assert pg.DoughFlattenModelEnv().render() is None


def test_model_vector_env_with_the_batched_greedy_policy():
    envs = gymnasium.make_vec(pg.MODEL_ENV_ID, num_envs=2, vectorization_mode="sync")
    policy = pg.GreedyPolicy(envs.get_attr("mapping")[0])
    obs, info = envs.reset(seed=0)
    assert obs["height_map_m"].shape == (2, 64, 64)
    assert info["seed"].tolist() == [0, 1]
    for _ in range(5):
        obs, reward, _, _, info = envs.step(policy(obs, info))
    assert reward.shape == (2,) and info["presses"].tolist() == [5, 5]
    envs.close()


def test_bad_options_fail_loudly():
    from pinsa.errors import ConfigError, InputError

    with pytest.raises(ConfigError, match="paper"):
        pg.DoughFlattenModelEnv(timing="measured")
    with pytest.raises(ConfigError, match="known profiles"):
        pg.DoughFlattenEnv(timing="fast")
    with pytest.raises(InputError, match="no such world"):
        pg.DoughFlattenModelEnv(world="mars")
    with pytest.raises(InputError, match="map_cells"):
        pg.DoughFlattenModelEnv(map_cells=1)


@pytest.mark.slow
def test_greedy_policy_on_the_station_env_presses_as_pinsa_run(need_gl):
    from pinsa.run import simulate_episode

    seed = 0
    ref = simulate_episode(FAST, "greedy", seed).episode
    env = pg.DoughFlattenEnv(config=FAST)
    first, last, rewards, terminated, truncated = _run_greedy(env, seed)
    ep = env.episode
    assert ep is not None and ref.outcome == "flat"
    assert (ep.outcome, ep.presses, ep.n_scans) == (ref.outcome, ref.presses, ref.n_scans)
    assert (terminated, truncated, last["outcome"], last["presses"]) == (
        True,
        False,
        "flat",
        ref.presses,
    )
    ours = [p for s in ep.scans for p in s.presses]
    theirs = [p for s in ref.scans for p in s.presses]
    for p, q in zip(ours, theirs, strict=True):
        # the action is float32: a press lands within its rounding (~1e-8 m) of the loop's
        assert p.xy_m == pytest.approx(q.xy_m, abs=1e-6)
        assert p.yaw_rad == pytest.approx(q.yaw_rad, abs=1e-6)
        assert p.ok
    assert [s.height_m for s in ep.scans] == pytest.approx([s.height_m for s in ref.scans])
    assert ep.duration_s == pytest.approx(ref.duration_s, abs=1e-6)
    # the rewards are the clock from the first observation on
    assert last["time_s"] == pytest.approx(ep.duration_s)
    assert sum(rewards) == pytest.approx(first["time_s"] - last["time_s"])


@pytest.mark.slow
def test_station_vector_env_steps(need_gl):
    envs = gymnasium.make_vec(pg.STATION_ENV_ID, num_envs=2, vectorization_mode="sync", config=FAST)
    obs, info = envs.reset(seed=[4, 7])
    assert obs["height_map_m"].shape == (2, 64, 64) and info["seed"].tolist() == [4, 7]
    obs, reward, _, _, info = envs.step(pg.GreedyPolicy(envs.get_attr("mapping")[0])(obs, info))
    assert info["presses"].tolist() == [1, 1] and (reward < -1.0).all()
    assert obs["height_m"].max() > 0.03
    envs.close()
