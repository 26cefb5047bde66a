"""Dough model files: ``pinsa fit``'s ``dough_model.toml`` and the learned model's file.

A physical model file is a TOML file with a ``[model]`` header (``kind = "physical"``,
``format_version``, where and how it was fitted) and full ``[dough]`` and ``[hand]`` tables;
its checksum (SHA-256 of the two tables as read) turns an edited or damaged file into a clear
error instead of a silently different model. ``pinsa.learning.dough_models.load_dough_model``
opens either kind by its suffix.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from pathlib import Path
from typing import Any

from pinsa import tomlout
from pinsa.config import from_table
from pinsa.dough import DoughParams, HandParams
from pinsa.dough.model import PhysicalModel
from pinsa.errors import ConfigError

MODEL_FORMAT_VERSION = 1


def _tables_checksum(dough: dict[str, Any], hand: dict[str, Any]) -> str:
    text = json.dumps({"dough": dough, "hand": hand}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _plain(obj: Any) -> dict[str, Any]:
    """A dataclass as TOML-ready plain values (tuples as lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(obj).items()}


def physical_model_toml(model: PhysicalModel, header: dict[str, Any] | None = None) -> str:
    """The text of a physical model file for ``model``; ``header`` adds keys to ``[model]``.

    Example:
        >>> text = physical_model_toml(PhysicalModel(), {"note": "the shipped values"})
        >>> parse_physical_model(text, "x.toml").dough == DoughParams()
        True
    """
    dough, hand = _plain(model.dough), _plain(model.hand)
    head = {
        "kind": "physical",
        "format_version": MODEL_FORMAT_VERSION,
        **(header or {}),
        "checksum_sha256": _tables_checksum(dough, hand),
    }
    comment = "pinsa dough model: the height-field physics with these values (pinsa fit)"
    return tomlout.dumps({"model": head, "dough": dough, "hand": hand}, comment)


def parse_physical_model(text: str, where: str) -> PhysicalModel:
    """Read a physical model file's text.

    Raises:
        ConfigError: not TOML, not a physical model, a newer format, a bad value, or a
            checksum that does not match the tables.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not a dough model file (not valid TOML: {exc})") from None
    head = doc.get("model")
    if not isinstance(head, dict) or head.get("kind") != "physical":
        raise ConfigError(
            f'{where}: not a physical dough model (no [model] kind = "physical"); '
            "make one with 'pinsa fit DATA.h5 --out dough_model.toml'"
        )
    version = head.get("format_version")
    if not isinstance(version, int) or version > MODEL_FORMAT_VERSION:
        raise ConfigError(
            f"{where}: dough model format {version!r}; this pinsa reads up to "
            f"{MODEL_FORMAT_VERSION} (upgrade pinsa or refit)"
        )
    dough, hand = doc.get("dough", {}), doc.get("hand", {})
    if head.get("checksum_sha256") != _tables_checksum(dough, hand):
        raise ConfigError(
            f"{where}: the [dough]/[hand] values do not match the file's checksum (edited or "
            "damaged); refit it with 'pinsa fit'"
        )
    return PhysicalModel(
        from_table(DoughParams, dough, f"{where} [dough]"),
        from_table(HandParams, hand, f"{where} [hand]"),
        label=str(head.get("label", "fitted")),
    )


def load_physical_model(path: str | Path) -> PhysicalModel:
    """Read a ``dough_model.toml``.

    Raises:
        ConfigError: missing or unreadable file, or see ``parse_physical_model``.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: dough model file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read dough model file ({exc})") from None
    return parse_physical_model(text, str(p))
