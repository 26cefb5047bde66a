"""Episodes and collections recorded before the model-layer move, to prove it changed nothing.

``python tests/golden.py`` rewrites ``tests/data/golden.json`` from the code as it is; do that only
when a change of behaviour is intended and said in the commit. ``tests/test_golden.py`` recomputes
every entry and compares bit for bit (floats by their exact ``repr``, arrays by SHA-256).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

GOLDEN = Path(__file__).resolve().parent / "data" / "golden.json"

#: (strategy, seed, press budget, faults spec or "") for the episodes recorded.
EPISODES = (
    ("greedy", 0, 6, ""),
    ("greedy", 3, 6, ""),
    ("greedy-random", 1, 6, ""),
    ("human-like", 2, 12, ""),
    ("twin-greedy", 4, 8, ""),
    ("twin-search", 0, 8, ""),
    ("greedy", 5, 6, "press_stop=0.3,camera_timeout=0.3,marker_hidden=0.5,max_press_failures"),
    ("greedy", 6, 6, "dough_pushed=0.5"),
)
#: (backend, presses, seed) of the collections recorded.
COLLECTIONS = (("model", 60, 0), ("station", 8, 1))


def _episode(strategy: str, seed: int, budget: int, faults: str) -> dict[str, Any]:
    from pinsa.config import load_station, parse_faults
    from pinsa.run import simulate_episode

    config = load_station(None)
    task = dataclasses.replace(config.task, max_presses=budget)
    if faults.endswith(",max_press_failures"):
        faults = faults.removesuffix(",max_press_failures")
        task = dataclasses.replace(task, max_press_failures=3)
    config = config.replace(task=task)
    if faults:
        config = config.replace(faults=parse_faults(faults))
    sim = simulate_episode(config, strategy, seed, "paper")
    ep = sim.episode
    return {
        "outcome": ep.outcome,
        "reason": ep.reason,
        "duration_s": repr(ep.duration_s),
        "heights_m": [repr(s.height_m) for s in ep.scans],
        "presses": [
            [repr(p.xy_m[0]), repr(p.xy_m[1]), repr(p.yaw_rad), p.source, p.ok]
            for s in ep.scans
            for p in s.presses
        ],
        "events": [e.kind for e in ep.events],
        "true_final_height_m": repr(sim.true_final_height_m),
        "volume_end_m3": repr(sim.volume_end_m3),
    }


def _collection(backend: str, presses: int, seed: int) -> dict[str, Any]:
    from pinsa.learning.collect import CollectJob, run_collect
    from pinsa.learning.dataset import load_dataset

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "d.h5"
        run_collect(CollectJob(out_path=path, presses=presses, seed=seed, backend=backend))
        ds = load_dataset(path)
        arrays = {
            name: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
            for name, a in sorted(ds.arrays().items())
        }
        return {"arrays": arrays, "end_reasons": list(ds.dough_end_reason)}


def episode_key(strategy: str, seed: int, budget: int, faults: str) -> str:
    return f"{strategy}/{seed}/{budget}/{faults}"


def collection_key(backend: str, presses: int, seed: int) -> str:
    return f"{backend}/{presses}/{seed}"


def record() -> dict[str, Any]:
    return {
        "episodes": {episode_key(*e): _episode(*e) for e in EPISODES},
        "collections": {collection_key(*c): _collection(*c) for c in COLLECTIONS},
    }


if __name__ == "__main__":
    doc = record()
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}", file=sys.stderr)
