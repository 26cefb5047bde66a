"""pinsa.gym's vector envs: env by env what single envs give, across episode ends, every mode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import pinsa.gym as pg  # noqa: E402
from pinsa.config import StationConfig  # noqa: E402
from pinsa.errors import InputError  # noqa: E402

BASE = StationConfig()
#: a budget of 5 presses and a stall after 2 presses on empty board: episodes end inside a run
CFG = BASE.replace(task=dataclasses.replace(BASE.task, max_presses=5, stall_scans=3))
#: a workspace corner: the shipped doughs never reach it
AIR = np.array([-1.0, -1.0, 0.0], np.float32)
SEED = 11
N = 3
STEPS = 13

#: (vectorization_mode, extra make_vec arguments): Gymnasium's two and the native batch
MODES = {
    "sync": ("sync", {}),
    "async": ("async", {}),
    "batch": ("vector_entry_point", {}),
    "batch-2-workers": ("vector_entry_point", {"workers": 2}),
}


def _make(mode: str, num_envs: int = N, config: StationConfig = CFG):
    vectorization_mode, extra = MODES[mode]
    return gymnasium.make_vec(
        pg.MODEL_ENV_ID,
        num_envs=num_envs,
        vectorization_mode=vectorization_mode,
        config=config,
        **extra,
    )


def _actions(t: int, obs: list, infos: list, policy, rng) -> np.ndarray:
    """Env 0 presses air (it stalls), env 1 follows Greedy (the budget ends it), env 2 at random
    on the dough.

    float32 actions on even steps, float64 on odd ones (a float32 rounding presses elsewhere);
    every fourth step env 2's is a float64 just off the box (clipped), which float32 cannot hold.
    """
    rows = [AIR, policy(obs[1], infos[1]), rng.uniform(-0.15, 0.15, 3)]
    if t % 4 == 3:
        rows[2] = np.array([1.0 + 1e-9, -0.3, 0.7])
    return np.stack(rows).astype(np.float64 if t % 2 else np.float32)


def _reference(steps: int):
    """N single envs reset with SEED + i and autoreset on the step after an end (NEXT_STEP)."""
    envs = [pg.DoughFlattenModelEnv(config=CFG) for _ in range(N)]
    policy = pg.GreedyPolicy(envs[0].mapping)
    rng = np.random.default_rng(5)
    first = [env.reset(seed=SEED + i) for i, env in enumerate(envs)]
    obs, infos = [o for o, _ in first], [i for _, i in first]
    ended = [False] * N
    out = []
    for t in range(steps):
        actions = _actions(t, obs, infos, policy, rng)
        results = []
        for i, env in enumerate(envs):
            if ended[i]:
                o, info = env.reset()
                results.append((o, 0.0, False, False, info))
            else:
                results.append(env.step(actions[i]))
            ended[i] = results[-1][2] or results[-1][3]
        obs, infos = [r[0] for r in results], [r[4] for r in results]
        out.append((actions, results))
    return first, out


@pytest.fixture(scope="module")
def reference():
    return _reference(STEPS)


def _check_obs(batch: dict, singles: list) -> None:
    # Gymnasium's Dict space sorts its keys, and its batches follow it
    assert list(batch) == sorted(singles[0])
    for key, value in batch.items():
        want = np.stack([o[key] for o in singles])
        assert value.dtype == want.dtype == np.float32 and value.shape == want.shape
        np.testing.assert_array_equal(value, want)


def _check_info(batch: dict, singles: list) -> None:
    # Gymnasium's batching: each key, then its mask, in the single env's order
    assert list(singles[0]) == list(pg.INFO_KEYS)
    assert list(batch) == [k for key in singles[0] for k in (key, f"_{key}")]
    for key in singles[0]:
        mask = batch[f"_{key}"]
        assert mask.dtype == np.bool_ and mask.all()
        values = batch[key]
        assert values.shape[0] == N
        for i, info in enumerate(singles):
            want = info[key]
            if isinstance(want, np.ndarray):
                assert values.dtype == want.dtype
                np.testing.assert_array_equal(values[i], want)
            else:
                assert values[i] == want, (key, i, values[i], want)
                assert type(values[i].item() if values.dtype != object else values[i]) is type(want)


@pytest.mark.parametrize("mode", list(MODES))
def test_vector_env_is_the_single_envs_env_by_env(mode, reference):
    first, steps = reference
    ends = 0
    envs = _make(mode)
    try:
        assert envs.num_envs == N
        assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
        assert envs.single_observation_space == pg.DoughFlattenModelEnv().observation_space
        obs, info = envs.reset(seed=SEED)
        _check_obs(obs, [o for o, _ in first])
        _check_info(info, [i for _, i in first])
        for actions, results in steps:
            obs, reward, terminated, truncated, info = envs.step(actions)
            _check_obs(obs, [r[0] for r in results])
            assert reward.dtype == np.float64 and terminated.dtype == truncated.dtype == np.bool_
            np.testing.assert_array_equal(reward, [float(r[1]) for r in results])
            np.testing.assert_array_equal(terminated, [r[2] for r in results])
            np.testing.assert_array_equal(truncated, [r[3] for r in results])
            _check_info(info, [r[4] for r in results])
            ends += int(terminated.sum() + truncated.sum())
    finally:
        envs.close()
    # every env ended an episode inside the run, and the next one was drawn from its generator
    assert ends >= N + 1
    last = [r[4] for r in steps[-1][1]]
    assert all(info["seed"] != SEED + i for i, info in enumerate(last))


def test_the_reference_run_ends_episodes_in_every_env(reference):
    _, steps = reference
    outcomes = {(i, r[4]["outcome"]) for _, results in steps for i, r in enumerate(results)}
    assert {(0, "stalled"), (1, "max_presses")} <= outcomes
    assert any(r[4]["outcome"] for _, results in steps for r in results[2:])
    # a clipped float64 action reached env 2 (the batch passes each row as given)
    assert any(a.dtype == np.float64 and a[2, 0] > 1.0 for a, _ in steps)


@pytest.mark.parametrize("mode", ["batch", "batch-2-workers"])
def test_reset_mask_resets_some_envs_as_sync_does(mode):
    mask = np.array([True, False, True])
    got, want = _make(mode), _make("sync")
    try:
        for envs in (got, want):
            envs.reset(seed=3)
            for _ in range(3):
                envs.step(np.tile(AIR, (N, 1)))  # env by env: stalled after 2, reset on the 3rd
        obs_got, info_got = got.reset(seed=[20, 21, 22], options={"reset_mask": mask})
        obs_want, info_want = want.reset(seed=[20, 21, 22], options={"reset_mask": mask})
        for key in obs_want:
            np.testing.assert_array_equal(obs_got[key], obs_want[key])
        assert list(info_got) == list(info_want)
        for key, value in info_want.items():
            assert info_got[key].dtype == value.dtype
            np.testing.assert_array_equal(info_got[key], value)
        assert info_got["seed"].tolist() == [20, 0, 22] and info_got["_seed"].tolist() == [1, 0, 1]
        step_got, step_want = got.step(np.tile(AIR, (N, 1))), want.step(np.tile(AIR, (N, 1)))
        for a, b in zip(step_got[1:4], step_want[1:4], strict=True):
            np.testing.assert_array_equal(a, b)
    finally:
        got.close()
        want.close()


def test_a_worker_raises_in_the_caller_and_closes_cleanly():
    envs = _make("batch-2-workers", num_envs=2)
    processes = list(envs.unwrapped._processes)
    assert len(processes) == 2 and all(p.is_alive() for p in processes)
    envs.reset(seed=0)
    bad = np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]], np.float32)
    with pytest.raises(ValueError, match="not three finite numbers") as caught:
        envs.step(bad)
    assert any("worker process" in note for note in caught.value.__notes__)
    assert envs.get_attr("mapping")[1] == pg.PressMapping(BASE.board.workspace_m, 64)
    envs.close()
    assert not any(p.is_alive() for p in processes)
    with pytest.raises(RuntimeError, match="closed"):
        envs.unwrapped.step(np.zeros((2, 3), np.float32))


def test_the_batch_is_the_default_of_make_vec_and_greedy_batches():
    envs = gymnasium.make_vec(pg.MODEL_ENV_ID, num_envs=2)
    assert isinstance(envs.unwrapped, pg.DoughFlattenModelVectorEnv)
    policy = pg.GreedyPolicy(envs.get_attr("mapping")[0])
    obs, info = envs.reset(seed=0)
    for _ in range(3):
        obs, reward, _, _, info = envs.step(policy(obs, info))
    assert info["presses"].tolist() == [3, 3] and (reward < 0).all()
    envs.close()


def test_bad_batch_arguments_fail_loudly():
    with pytest.raises(InputError, match="workers"):
        pg.DoughFlattenModelVectorEnv(2, workers=3)
    with pytest.raises(InputError, match="num_envs"):
        pg.DoughFlattenModelVectorEnv(0)
    with pytest.raises(InputError, match="render"):
        pg.DoughFlattenModelVectorEnv(2, render_mode="rgb_array")
    with pytest.raises(InputError, match="no such world"):
        pg.DoughFlattenModelVectorEnv(2, world="mars")
    with pytest.raises(InputError, match="next step only"):
        pg.DoughFlattenModelVectorEnv(2, autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)
    envs = pg.DoughFlattenModelVectorEnv(2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="2 actions of three numbers expected"):
        envs.step(np.zeros((3, 3), np.float32))
    with pytest.raises(InputError, match="3 seeds for 2 envs"):
        envs.reset(seed=[1, 2, 3])
    envs.close()
