"""The same seeds give the same episodes and datasets as before the model-layer move, bit for bit.

``tests/data/golden.json`` was written by ``python tests/golden.py`` on the code before
``pinsa.dough`` existed; each entry is recomputed here and must match exactly.
"""

from __future__ import annotations

import json

import pytest

import golden

pytestmark = pytest.mark.slow

RECORDED = json.loads(golden.GOLDEN.read_text())


@pytest.mark.parametrize("spec", golden.EPISODES, ids=lambda e: golden.episode_key(*e))
def test_episode_is_bit_for_bit_the_recorded_one(spec, need_gl):
    assert golden._episode(*spec) == RECORDED["episodes"][golden.episode_key(*spec)]


@pytest.mark.parametrize("spec", golden.COLLECTIONS, ids=lambda c: golden.collection_key(*c))
def test_collection_is_bit_for_bit_the_recorded_one(spec, need_gl):
    assert golden._collection(*spec) == RECORDED["collections"][golden.collection_key(*spec)]
