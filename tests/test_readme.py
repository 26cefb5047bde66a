"""The README tells one truth (issue 22, 2.5): its defaults are the code's, its figures sourced.

A figure the README quotes from a benchmark names it (`bench_NAME`); each such benchmark must
exist and have its section in BENCHMARKS.md, so the figure can be found and remade.
"""

from __future__ import annotations

import re
from pathlib import Path

from pinsa.config import TaskConfig

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BENCHMARKS = (ROOT / "BENCHMARKS.md").read_text(encoding="utf-8")


def _paragraph(starting: str) -> str:
    start = README.index(starting)
    return README[start : README.index("\n\n", start)]


def test_the_flat_rule_the_readme_calls_the_default_is_the_codes():
    flat = _paragraph("When is it flat?")
    default = TaskConfig().confirm_frames
    assert f"By default, when it truly is: `[task] confirm_frames = {default}`" in flat
    assert "`confirm_frames = 0` is the paper's rule" in flat
    assert "By default by the paper's rule" not in README


def test_the_h_bias_is_quoted_with_its_conditions_and_its_source():
    flat = _paragraph("When is it flat?")
    # the single-frame figure from its benchmark, the fused one from where it was measured
    assert "`bench_height_error`" in flat and "`pinsa.task`" in flat
    for stale in ("~0.7 mm", "+0.3 ± 0.9", "+0.3 +- 0.9"):
        assert stale not in README


def test_every_benchmark_the_readme_cites_exists_and_has_its_section():
    cited = sorted(set(re.findall(r"`(bench_[a-z0-9_]+)`", README)))
    assert cited, "the README cites no benchmark"
    for name in cited:
        assert (ROOT / "benchmarks" / f"{name}.py").is_file(), name
        assert f"<!-- bench:{name} -->" in BENCHMARKS, f"{name} has no section in BENCHMARKS.md"
