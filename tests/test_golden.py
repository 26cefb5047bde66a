"""The same seeds give the same episodes and datasets as recorded, on any x86-64 CPU.

Decisions are compared exactly, continuous values within ``golden.TOLERANCE`` (see ``golden.py``
for why), and a failure names what diverged first. ``PINSA_GOLDEN_STRICT=DIR`` compares bit for
bit against a baseline of this machine instead (``python tests/golden.py --strict-baseline DIR``).

The last tests show the tolerance is right both ways: a perturbation at the level a CPU's SIMD
path makes (1e-12 m of the dough, one float32 ulp of every camera pixel) passes; a real change of
behaviour (spring-back +1e-3, one press moved one cell, one point of a cloud moved 1 mm) fails.
"""

from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest

import golden

pytestmark = pytest.mark.slow

RECORDED = json.loads(golden.GOLDEN.read_text())
STRICT = golden.strict_baseline()


@pytest.fixture(scope="module")
def collections() -> dict[str, tuple[dict[str, np.ndarray], list]]:
    """Each golden collection made once per worker: its arrays and end reasons."""
    return {golden.collection_key(*c): golden.collect_arrays(*c) for c in golden.COLLECTIONS}


@pytest.mark.parametrize("spec", golden.EPISODES, ids=lambda e: golden.episode_key(*e))
def test_episode_is_the_recorded_one(spec, need_gl):
    key = golden.episode_key(*spec)
    got = golden.run_episode_record(*spec)
    if STRICT is not None:
        baseline = json.loads((STRICT / "episodes.json").read_text())[key]
        assert golden.compare_episode(got, baseline, strict=True) is None
        return
    diverged = golden.compare_episode(got, RECORDED["episodes"][key])
    assert diverged is None, f"{key}: {diverged}"


@pytest.mark.parametrize("spec", golden.COLLECTIONS, ids=lambda c: golden.collection_key(*c))
def test_collection_is_the_recorded_one(spec, collections, need_gl):
    key = golden.collection_key(*spec)
    arrays, reasons = collections[key]
    if STRICT is not None:
        base_arrays, base_reasons = golden.load_strict_collection(STRICT, spec)
        assert reasons == base_reasons
        assert golden.compare_arrays_strict(arrays, base_arrays) is None
        return
    got = {
        "arrays": {n: golden.fingerprint(n, a, arrays) for n, a in arrays.items()},
        "end_reasons": reasons,
    }
    diverged = golden.compare_collection(got, RECORDED["collections"][key])
    assert diverged is None, f"{key}: {diverged}"


# --- the tolerance, both ways -----------------------------------------------------------------

SPEC = ("greedy", 0, 6, "")
WANT = RECORDED["episodes"][golden.episode_key(*SPEC)]


def _perturb_dough(monkeypatch) -> None:
    """Every dough cell 1e-12 m higher or lower (a pattern, so no two neighbours move alike)."""
    import pinsa.sim.station as station

    real = station.new_dough

    def perturbed(*args, **kwargs):
        dough = real(*args, **kwargs)
        ny, nx = dough.h_m.shape
        sign = np.where((np.arange(ny)[:, None] * 7 + np.arange(nx)[None, :] * 3) % 5 < 2, 1, -1)
        dough.h_m[...] = np.where(dough.h_m > 0, dough.h_m + 1e-12 * sign, 0.0)
        return dough

    monkeypatch.setattr(station, "new_dough", perturbed)


def _perturb_frames(monkeypatch) -> None:
    """Every valid pixel of every frame one float32 ulp further (what another SIMD path gives)."""
    from pinsa.station.base import Camera

    real = Camera.capture

    def perturbed(self, timeout_s=1.0):
        frame = real(self, timeout_s)
        valid = frame.depth_m > 0
        depth = np.where(valid, np.nextafter(frame.depth_m, np.float32(np.inf)), 0)
        points = np.where(valid[..., None], np.nextafter(frame.points_m, np.float32(np.inf)), 0)
        return dataclasses.replace(
            frame, depth_m=depth.astype(np.float32), points_m=points.astype(np.float32)
        )

    monkeypatch.setattr(Camera, "capture", perturbed)


@pytest.mark.parametrize("perturb", [_perturb_dough, _perturb_frames], ids=["dough", "frames"])
def test_a_perturbation_at_the_cpus_level_changes_the_run_and_still_passes(
    perturb, monkeypatch, need_gl
):
    plain = golden.run_episode_record(*SPEC)
    perturb(monkeypatch)
    got = golden.run_episode_record(*SPEC)
    # it did reach the run (else this test would prove nothing) ...
    assert golden.compare_episode(got, plain, strict=True) is not None
    # ... and the portable comparison lets it through
    assert golden.compare_episode(got, WANT) is None


def test_a_spring_back_higher_by_1e_3_fails_and_says_where(monkeypatch, need_gl):
    import pinsa.config as config_module

    real = config_module.load_station

    def stiffer(path):
        config = real(path)
        dough = dataclasses.replace(config.dough, spring_back=config.dough.spring_back + 1e-3)
        return config.replace(dough=dough)

    monkeypatch.setattr(config_module, "load_station", stiffer)
    diverged = golden.compare_episode(golden.run_episode_record(*SPEC), WANT)
    # the first press is the same; the scan after it is where the stiffer dough shows
    assert diverged is not None and diverged.startswith("scan 1 ") and "recorded" in diverged


def test_one_press_moved_one_cell_fails_and_names_the_press():
    from pinsa.config import StationConfig

    cell_m = StationConfig().dough.cell_m
    for k in range(len(WANT["presses"])):
        moved = copy.deepcopy(WANT)
        moved["presses"][k][1] += cell_m
        diverged = golden.compare_episode(moved, WANT)
        assert diverged is not None and f"press {k} y_m" in diverged
        assert f"off by +{cell_m:.3g}" in diverged


def test_a_decision_differs_exactly():
    other = copy.deepcopy(WANT)
    other["presses_per_scan"][2] = 2
    assert "scan 2 presses" in golden.compare_episode(other, WANT)
    other = copy.deepcopy(WANT)
    other["heights_m"].pop()
    assert "scans: " in golden.compare_episode(other, WANT)


def test_a_collection_one_ulp_off_passes_and_one_point_moved_fails(collections, need_gl):
    spec = golden.COLLECTIONS[1]
    key = golden.collection_key(*spec)
    arrays, reasons = collections[key]
    want = RECORDED["collections"][key]

    def record(arrays):
        got = {n: golden.fingerprint(n, a, arrays) for n, a in arrays.items()}
        return {"arrays": got, "end_reasons": reasons}

    assert golden.compare_collection(record(arrays), want) is None
    ulp = {
        n: np.nextafter(a, np.inf).astype(a.dtype) if a.dtype.kind == "f" else a
        for n, a in arrays.items()
    }
    assert golden.compare_arrays_strict(ulp, arrays) is not None
    assert golden.compare_collection(record(ulp), want) is None

    moved = {n: a.copy() for n, a in arrays.items()}
    cloud = 3
    first = int(arrays["clouds/offsets"][cloud])
    moved["clouds/points_m"][first + 10, 2] += np.float32(1e-3)
    diverged = golden.compare_collection(record(moved), want)
    last = int(arrays["clouds/offsets"][cloud + 1])
    assert diverged is not None and f"clouds/points_m rows {first}:{last} column 2" in diverged

    moved = {n: a.copy() for n, a in arrays.items()}
    moved["samples/press_xy_m"][5, 0] += 2e-3
    assert "samples/press_xy_m[flat 10]" in golden.compare_collection(record(moved), want)
