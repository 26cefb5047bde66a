"""A small press dataset from the dough model, shared by the predictor and training tests."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from pinsa.learning.collect import CollectJob, run_collect

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def model_dataset(tmp_path_factory) -> Path:
    """~120 presses on ~5 doughs, collected from the dough physics (no renderer)."""
    path = tmp_path_factory.mktemp("data") / "model.h5"
    run_collect(CollectJob(out_path=path, presses=120, seed=11, backend="model"))
    return path
