"""A tiny benchmark end to end, and the claims arithmetic on hand-made rows."""

from __future__ import annotations

import json

import pytest

from pinsa.bench.table1 import BenchJob, EpisodeRow, check_claims, run_bench, table1_markdown


def row(strategy, seed, presses, duration_s, scans=10):
    return EpisodeRow(
        strategy,
        seed,
        "flat",
        presses,
        scans,
        duration_s,
        0.0,
        0.0,
        presses / duration_s,
        0.024,
        0.024,
        1.0,
    )


def test_claims_are_checked_paired_by_seed():
    rows = [row("greedy", s, 30 + s % 3, 240.0) for s in range(12)]
    rows += [row("human-like", s, 40 + s % 2, 140.0, scans=3) for s in range(12)]
    rows += [row("nn-greedy", s, 31, 180.0) for s in range(12)]
    rows += [row("greedy-random", s, 29, 200.0) for s in range(12)]
    claims = check_claims(rows)
    assert (
        claims[0].startswith("Greedy needs fewer presses than Human-like")
        and ": reproduced" in claims[0]
    )
    assert ": reproduced" in claims[1]  # nn-greedy faster
    assert ": reproduced" in claims[2]  # presses close (31 vs ~31)
    assert "NOT reproduced" in claims[3]  # greedy-random pressed less than nn-greedy here
    assert (
        "Human-like has the highest presses per second" in claims[4] and ": reproduced" in claims[4]
    )
    md = table1_markdown(tuple(rows), ("greedy", "human-like", "nn-greedy", "greedy-random"))
    assert "| greedy | 31.0 ± 0.9 | 30 |" in md


def test_too_few_seeds_are_not_called_a_failure():
    rows = [row("greedy", s, 30, 240.0) for s in range(3)]
    rows += [row("human-like", s, 40, 140.0) for s in range(3)]
    assert "not significant over 3 seeds" in check_claims(rows)[0]


@pytest.mark.slow
def test_tiny_benchmark_end_to_end(tmp_path):
    station = tmp_path / "short.toml"
    station.write_text("[task]\nmax_presses = 3\n")  # a few presses show the pipeline works
    res = run_bench(
        BenchJob(
            strategies=("greedy", "human-like"),
            seeds=2,
            workers=1,
            out_dir=tmp_path,
            first_seed=7,
            station_path=station,
        )
    )
    assert len(res.rows) == 4
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["format_version"] == 1 and doc["seeds"] == [7, 8]
    g = doc["strategies"]["greedy"]
    assert len(g["presses"]["values"]) == 2 and g["paper"]["presses"] == 30
    assert g["outcomes"] == {"max_presses": 2}
    for name in ("table1.md", "table1.png", "fig6_human-like.png", "fig7_greedy.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert "| human-like |" in (tmp_path / "table1.md").read_text()
