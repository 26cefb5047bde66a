"""``pinsa fit`` on too little data warns, and says whether a held-out difference is real."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pinsa.cli import main
from pinsa.errors import InputError
from pinsa.learning.collect import CollectJob, run_collect
from pinsa.learning.fit import MIN_BOOTSTRAP_DOUGHS, paired_bootstrap
from pinsa.learning.fit_job import (
    MIN_TRAIN_DOUGHS,
    MIN_TRAIN_PRESSES,
    FitJob,
    data_warning,
    run_fit,
)


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    """The issue's case: 30 presses on 2 doughs, so split seed 0 trains on 10 presses of one."""
    out = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    run_collect(CollectJob(out_path=out, presses=30, seed=0, backend="model"))
    return out


@pytest.fixture(scope="module")
def adequate_data(tmp_path_factory):
    """200 presses on 7 doughs: split seed 0 trains on 142 presses of 5."""
    out = tmp_path_factory.mktemp("adequate") / "adequate.h5"
    run_collect(CollectJob(out_path=out, presses=200, seed=11, backend="model"))
    return out


def _fit(data, tmp_path, capsys):
    out = tmp_path / "m.toml"
    args = ["fit", str(data), "--out", str(out), "--max-evaluations", "3", "--quiet"]
    assert main(args) == 0
    std = capsys.readouterr()
    return std.out, std.err, json.loads((tmp_path / "m.toml.json").read_text())


def test_a_fit_on_ten_presses_of_one_dough_warns_on_stderr_and_in_the_report(
    tiny_data, tmp_path, capsys
):
    out, err, report = _fit(tiny_data, tmp_path, capsys)
    assert (report["n_train_presses"], len(report["train_doughs"])) == (10, 1)
    # one line, even with --quiet: what, why and what to do
    assert err.count("\n") == 1 and "warning" in err
    assert (
        "10 training presses on 1 dough" in err
        and f"below the {MIN_TRAIN_PRESSES} presses on {MIN_TRAIN_DOUGHS} doughs" in err
    )
    assert "--resume" in err
    assert report["warnings"] == [err.strip()]
    assert report["training_minimum"] == {"presses": MIN_TRAIN_PRESSES, "doughs": MIN_TRAIN_DOUGHS}
    assert "warning" not in out


def test_an_adequate_training_set_is_not_warned_about(adequate_data, tmp_path):
    job = FitJob(dataset_path=adequate_data, out_path=tmp_path / "m.toml", max_evaluations=1)
    said: list[str] = []
    report = run_fit(job, warn=said.append)
    n, d = report.report["n_train_presses"], len(report.report["train_doughs"])
    assert n >= MIN_TRAIN_PRESSES and d >= MIN_TRAIN_DOUGHS  # the fixture is adequate
    assert said == [] and report.report["warnings"] == [] and report.warnings == ()
    # the minimum is both counts: enough presses on too few doughs (or the reverse) warns
    assert data_warning(MIN_TRAIN_PRESSES, MIN_TRAIN_DOUGHS) is None
    assert data_warning(10 * MIN_TRAIN_PRESSES, MIN_TRAIN_DOUGHS - 1) is not None
    assert data_warning(MIN_TRAIN_PRESSES - 1, 10 * MIN_TRAIN_DOUGHS) is not None


def test_the_report_has_the_interval_and_the_summary_says_better_only_when_it_excludes_zero(
    tiny_data, tmp_path, capsys
):
    out, _, report = _fit(tiny_data, tmp_path, capsys)
    (c,) = report["heldout_comparison"]
    assert (c["model"], c["baseline"]) == ("fitted", "default")
    lo, hi = c["interval_m"]
    assert lo <= c["mean_difference_m"] <= hi
    assert (c["confidence"], c["resamples"], c["n_presses"]) == (0.95, 2000, 20)
    # one held-out dough: presses are resampled, and the report says why that is weak
    assert c["resampled"] == "presses" and "not independent" in c["why_resampled"]
    line = next(x for x in out.splitlines() if "fitted vs default" in x)
    assert ("better" in line) == (hi < 0.0)
    assert c["verdict"] in line


def _doughs(rng, n_doughs, n, offset=0.0, noise=0.0):
    """Per-press errors on ``n_doughs`` doughs, and a second model's (offset, noise)."""
    base = [rng.uniform(0.8e-3, 1.4e-3, n) for _ in range(n_doughs)]
    return [b + offset + rng.normal(0.0, noise, n) for b in base], base


def test_identical_errors_are_no_difference_with_a_zero_interval():
    _, base = _doughs(np.random.default_rng(0), 1, 20)
    c = paired_bootstrap([b.copy() for b in base], base)
    assert c.interval_m == (0.0, 0.0) and c.mean_difference_m == 0.0
    assert c.verdict == "no difference"


def test_a_clearly_better_model_has_an_interval_that_excludes_zero():
    model, base = _doughs(np.random.default_rng(1), 6, 20, offset=-0.05e-3, noise=0.02e-3)
    c = paired_bootstrap(model, base)
    assert c.interval_m[1] < 0.0 and c.verdict == "better"
    assert c.resampled == "doughs" and c.n_doughs == 6 >= MIN_BOOTSTRAP_DOUGHS
    worse = paired_bootstrap(base, model)
    assert worse.interval_m[0] > 0.0 and worse.verdict == "worse"


def test_noise_around_zero_is_not_distinguishable():
    model, base = _doughs(np.random.default_rng(2), 1, 20, noise=0.05e-3)
    c = paired_bootstrap(model, base)
    lo, hi = c.interval_m
    assert lo < 0.0 < hi and c.verdict == "not distinguishable"
    assert c.resampled == "presses" and c.n_presses == 20
    # either way round: a mean below zero is not "better" while the interval holds zero
    back = paired_bootstrap(base, model)
    assert back.mean_difference_m == pytest.approx(-c.mean_difference_m)
    assert back.verdict == "not distinguishable"


def test_the_interval_is_seeded_and_holds_the_observed_mean():
    model, base = _doughs(np.random.default_rng(3), 7, 15, offset=0.01e-3, noise=0.05e-3)
    a, b = paired_bootstrap(model, base, seed=4), paired_bootstrap(model, base, seed=4)
    assert a == b
    assert paired_bootstrap(model, base, seed=5).interval_m != a.interval_m
    observed = float(np.mean(np.concatenate(model) - np.concatenate(base)))
    assert a.mean_difference_m == pytest.approx(observed)
    assert a.interval_m[0] <= observed <= a.interval_m[1]


def test_a_press_either_model_lacks_is_left_out_of_both_and_unpaired_errors_are_refused():
    model, base = _doughs(np.random.default_rng(6), 1, 10)
    model[0][3] = np.nan
    assert paired_bootstrap(model, base).n_presses == 9
    with pytest.raises(InputError, match="same presses"):
        paired_bootstrap(model, [base[0][:5]])
