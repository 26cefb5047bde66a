"""What a station owner hits in the first hour (issue 22, 2.2 and 2.10): refusals before anything
opens, each with a one-line reason: a replayed camera never drives a moving arm, ``--world`` is
for the simulated station only, and ``--dough-model`` goes only to a strategy that presses one."""

from __future__ import annotations

import pytest

from pinsa.cli import main


def _one_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith("pinsa: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


def _station(tmp_path, text: str):
    path = tmp_path / "station.toml"
    path.write_text(text)
    return path


def test_world_is_refused_on_a_hardware_station(tmp_path, capsys, monkeypatch):
    # nothing may open: the refusal comes before any device is touched
    monkeypatch.setattr("pinsa.backends.factory.open_station", pytest.fail)
    station = _station(tmp_path, '[camera]\nbackend = "replay"\nreplay_path = "r.npz"\n')
    for verb in (["run"], ["bench", "--strategies", "greedy"], ["collect"]):
        out = ["--out", str(tmp_path / "out.h5" if verb == ["collect"] else tmp_path / "o")]
        argv = [*verb, "--station", str(station), "--world", "creep", *out]
        assert main(argv) == 2
        _one_error(capsys, "--world creep: a simulated world", "'replay'", "drop --world")


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["run", "--strategy", "greedy"], "greedy takes no dough model"),
        (["run", "--strategy", "oracle"], "oracle takes no dough model"),
        (["bench", "--strategies", "greedy,human-like"], "greedy, human-like take no dough model"),
    ],
)
def test_dough_model_is_refused_where_no_strategy_presses_one(tmp_path, capsys, argv, named):
    model = tmp_path / "dough_model.toml"
    assert main([*argv, "--dough-model", str(model), "--out", str(tmp_path / "o")]) == 2
    _one_error(capsys, f"--dough-model {model}: {named}", "twin-search", "mpc")


def test_a_strategy_that_presses_a_dough_model_is_not_refused(tmp_path, capsys):
    # it gets past the refusal to the model file itself, which is missing
    model = tmp_path / "missing.toml"
    argv = ["run", "--strategy", "mpc", "--dough-model", str(model), "--out", str(tmp_path / "o")]
    assert main(argv) != 0
    err = capsys.readouterr().err
    assert "takes no dough model" not in err and "missing.toml" in err
