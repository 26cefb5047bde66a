"""Open any dough model file: ``pinsa fit``'s physical ``.toml`` or a learned model."""

from __future__ import annotations

from pathlib import Path

from pinsa.dough.model import DoughModel
from pinsa.learning.model_file import load_physical_model


def load_dough_model(path: str | Path) -> DoughModel:
    """A fitted physical model (``.toml``) or a learned one (any other suffix).

    Raises:
        ConfigError / InputError: the file is missing, damaged or not a dough model.
    """
    if Path(path).suffix.lower() == ".toml":
        return load_physical_model(path)
    from pinsa.learning.dynamics import LearnedModel  # torch, only when asked for

    return LearnedModel.load(path)
