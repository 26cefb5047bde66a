"""The learned dynamics model: its twins, its training, its file and the file's errors."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
import torch

from pinsa.dough import Dough, DoughParams
from pinsa.dough.heightfield import press_yaw_rad
from pinsa.dough.model import PhysicalModel
from pinsa.errors import InputError
from pinsa.learning.dough_models import load_dough_model
from pinsa.learning.dynamics import (
    MODEL_KIND,
    DynamicsSpec,
    LearnedDough,
    LearnedModel,
    train_learned,
)
from pinsa.learning.fit import DoughPresses, k_step_error, predict

#: a small window and network, so that a few epochs take a second
SPEC = DynamicsSpec(cells_u=24, cells_v=20, cell_m=0.008, width=4)


def _doughs(n_doughs: int = 3, presses: int = 6) -> list[DoughPresses]:
    """Doughs pressed by a stiffer, flowing dough than the base model's (something to learn)."""
    world = dataclasses.replace(DoughParams(), spring_back=0.35, bulge_m=0.012)
    out = []
    for k in range(n_doughs):
        dough = Dough.random(world, np.random.default_rng(k))
        maps, xy, yaw = [dough.h_m.copy()], [], []
        for _ in range(presses):
            p = dough.highest_xy_m()
            y = press_yaw_rad(dough, p)
            dough.press(p, y)
            maps.append(dough.h_m.copy())
            xy.append(p)
            yaw.append(y)
        out.append(
            DoughPresses(
                dough_id=k,
                maps_m=np.stack(maps).astype(np.float32),
                before=np.arange(presses),
                after=np.arange(1, presses + 1),
                press_xy_m=np.array(xy, dtype=np.float64),
                yaw_rad=np.array(yaw, dtype=np.float64),
            )
        )
    return out


@pytest.fixture(scope="module")
def doughs() -> list[DoughPresses]:
    return _doughs()


@pytest.fixture(scope="module")
def trained(doughs) -> LearnedModel:
    return train_learned(
        doughs, PhysicalModel(), spec=SPEC, epochs=12, unroll=2, val_fraction=0.0,
        learning_rate=2e-3, batch_size=2, refresh_every=4,
    )  # fmt: skip


def test_an_untrained_residual_model_is_the_physics(doughs):
    base = PhysicalModel()
    model = LearnedModel.untrained(base, SPEC)
    d = doughs[0]
    np.testing.assert_array_equal(predict(model, d, 0, 3), predict(base, d, 0, 3))


def test_training_beats_the_untrained_model_on_its_presses(doughs, trained):
    untrained = LearnedModel.untrained(PhysicalModel(), trained.spec)
    before = k_step_error(untrained, doughs, 2).mae_m
    after = k_step_error(trained, doughs, 2).mae_m
    assert after < 0.9 * before
    assert trained.info["best_epoch"] == 12 and trained.info["unrolled_pairs"] > 0


def test_the_same_seed_trains_the_same_weights(doughs):
    def run(seed: int) -> dict[str, torch.Tensor]:
        m = train_learned(
            doughs[:2], PhysicalModel(), spec=SPEC, epochs=2, unroll=2, seed=seed,
            refresh_every=1, batch_size=4,
        )  # fmt: skip
        return m.network.state_dict()

    a, b, c = run(3), run(3), run(4)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_a_learned_dough_copy_is_independent_and_keeps_its_model(doughs, trained):
    d = doughs[1]
    twin = trained.from_map(d.maps_m[0].astype(np.float64))
    assert isinstance(twin, LearnedDough)
    h0 = twin.h_m.copy()
    trial = twin.copy()
    assert isinstance(trial, LearnedDough) and trial.model is trained
    effect = trial.press(tuple(d.press_xy_m[0]), float(d.yaw_rad[0]))
    np.testing.assert_array_equal(twin.h_m, h0)
    assert not np.array_equal(trial.h_m, h0) and (trial.h_m >= 0).all()
    # every changed cell lies in the reported window, the grid's border stays clear
    r0, r1, c0, c1 = effect.window
    outside = np.ones(h0.shape, bool)
    outside[r0:r1, c0:c1] = False
    np.testing.assert_array_equal(trial.h_m[outside], h0[outside])
    assert not trial.h_m[[0, -1], :].any() and not trial.h_m[:, [0, -1]].any()


def test_a_model_without_physics_trains_and_presses(doughs):
    model = train_learned(
        doughs[:2], PhysicalModel(), residual=False, spec=SPEC, epochs=2, unroll=1,
        batch_size=4,
    )  # fmt: skip
    assert model.spec.channels == SPEC.channels - 1 and not model.residual
    pred = predict(model, doughs[2], 0, 2)
    assert pred.shape == doughs[2].maps_m[0].shape and (pred >= 0).all()


def test_save_and_load_give_identical_predictions(tmp_path, doughs, trained):
    path = tmp_path / "learned.pt"
    trained.save(path, info={"note": "test"})
    loaded = LearnedModel.load(path)
    assert loaded.spec == trained.spec and loaded.base == trained.base
    assert loaded.info == {"note": "test"}
    for d in doughs:
        np.testing.assert_array_equal(predict(loaded, d, 0, 3), predict(trained, d, 0, 3))
    # the model files' one entry point opens it by its suffix
    assert isinstance(load_dough_model(path), LearnedModel)


def _one_line_error(path) -> str:
    with pytest.raises(InputError) as err:
        LearnedModel.load(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_damaged_truncated_foreign_and_newer_files_are_clean_errors(tmp_path, trained):
    good = trained.to_bytes()
    flipped = bytearray(good)
    # a byte in the middle of the weights: the checksum (or the unpickler) catches it
    start = good.index(b"data/0") + 2000
    flipped[start : start + 8] = bytes(8)
    cases = {
        "flipped.pt": bytes(flipped),
        "truncated.pt": good[: len(good) // 2],
        "text.pt": b"hello, not a model\n",
        "empty.pt": b"",
    }
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        _one_line_error(tmp_path / name)
    assert "not found" in _one_line_error(tmp_path / "missing.pt")

    doc = torch.load(io.BytesIO(good), weights_only=True)
    for name, change, words in (
        ("foreign.pt", {"kind": "pinsa-next-highest"}, "not a learned dough model"),
        ("newer.pt", {"format_version": 99}, "format_version 99"),
        ("spec.pt", {"spec": {**doc["spec"], "cells_u": 23}}, "spec is invalid"),
        ("sum.pt", {"weights_sha256": "0" * 64}, "checksum"),
    ):
        buf = io.BytesIO()
        torch.save({**doc, **change}, buf)
        (tmp_path / name).write_bytes(buf.getvalue())
        assert words in _one_line_error(tmp_path / name)
    assert doc["kind"] == MODEL_KIND


def test_importing_the_module_does_not_import_torch():
    import subprocess
    import sys

    code = "import sys, pinsa.learning.dynamics; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
