"""One engine under every driver: run, bench, collect, both envs and the paper fit press alike.

Greedy on the model station (``pinsa.sim.model``), where nothing draws noise, presses the same
points whichever driver runs it, and the drivers differ only where their rules say so:

- the Gymnasium env's action is float32, so its presses land within that rounding of the loop's;
- collect draws each dough from (seed, dough id) (``collect.dough_rng``), so its dough is not
  ``pinsa run --seed``'s: it is compared with the loop run on that dough, and it presses the
  highest point for ``highest_fraction = 1`` (Greedy's rule) to its own per-dough budget;
- the paper fit reports counts only (``ModelEpisode``).
"""

from __future__ import annotations

import pytest

from pinsa.backends.factory import open_station
from pinsa.config import StationConfig, model_station, to_toml
from pinsa.loop import run_episode
from pinsa.run import run_on_station
from pinsa.strategies import StrategyContext, make_strategy

SEED = 3


def _presses(episode):
    return [(p.xy_m, p.yaw_rad) for s in episode.scans for p in s.presses]


@pytest.fixture(scope="module")
def reference():
    """``pinsa run``'s path on the model station: Greedy, seed 3, to flat."""
    run = run_on_station(model_station(StationConfig()), "greedy", SEED)
    assert run.episode.outcome == "flat" and run.true_flat
    return run.episode


def test_bench_presses_as_run(reference, tmp_path):
    from pinsa.bench.table1 import EpisodeSpec, run_spec

    station = tmp_path / "model.toml"
    station.write_text(to_toml(model_station(StationConfig())), encoding="utf-8")
    row = run_spec(EpisodeSpec("greedy", SEED, "paper", str(station), None, None))
    assert (row.outcome, row.presses, row.scans) == (
        reference.outcome,
        reference.presses,
        reference.n_scans,
    )
    assert row.duration_s == reference.duration_s


def test_the_paper_fits_episode_presses_as_run(reference):
    from pinsa.bench.paper_fit import World, run_model_episode

    got = run_model_episode("greedy", SEED, World(), StationConfig(), depth_noise_m=0.0)
    assert (got.outcome, got.presses, got.scans) == (
        reference.outcome,
        reference.presses,
        reference.n_scans,
    )
    assert got.final_height_m == reference.final_height_m


def test_the_model_env_presses_as_run(reference):
    pytest.importorskip("gymnasium")
    import pinsa.gym as pg

    env = pg.DoughFlattenModelEnv()
    policy = pg.GreedyPolicy(env.mapping)
    obs, info = env.reset(seed=SEED)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        done = terminated or truncated
    episode = env.episode
    assert episode is not None
    assert (episode.outcome, episode.presses, episode.n_scans) == (
        reference.outcome,
        reference.presses,
        reference.n_scans,
    )
    for (xy, yaw), (want_xy, want_yaw) in zip(_presses(episode), _presses(reference), strict=True):
        # the action is float32: a press lands within its rounding of the loop's
        assert xy == pytest.approx(want_xy, abs=1e-6)
        assert yaw == pytest.approx(want_yaw, abs=1e-6)


def test_collect_presses_as_the_loop_on_its_dough():
    import dataclasses

    from pinsa.learning.collect import CollectJob, dough_rng, press_dough_on_model

    job = CollectJob(out_path="unused.h5", seed=SEED, highest_fraction=1.0, backend="model")
    record = press_dough_on_model(StationConfig(), job, 0, lambda: None)
    base = model_station(StationConfig())
    cfg = base.replace(task=dataclasses.replace(base.task, max_presses=job.max_presses_per_dough))
    rng = dough_rng(SEED, 0)
    greedy = make_strategy("greedy", StrategyContext.of(cfg))
    with open_station(cfg, rng) as station:
        episode = run_episode(station, greedy, cfg, rng)
    assert record.press_xy_m == tuple(xy for xy, _ in _presses(episode))
    assert record.yaw_rad == tuple(yaw for _, yaw in _presses(episode))
    assert len(record.clouds) == episode.n_scans
    assert record.end_reason == {"max_presses": "cap"}.get(episode.outcome, episode.outcome)
