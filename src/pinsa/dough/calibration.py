"""The references the dough model's defaults were calibrated against (paper 4 and 7).

Ground-truth Greedy on the true height field (how many presses the paper's rule needs on a model
dough) and the paper's Fig. 3 press-effect measures sampled over random presses; both run on the
model alone, with no camera (``python benchmarks/bench_dough.py`` reports them).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pinsa.dough.hand import HandParams
from pinsa.dough.heightfield import Dough, PressEffect, press_yaw_rad
from pinsa.dough.params import DoughParams
from pinsa.errors import InputError

Array = NDArray[np.float64]


def press_effect_metrics(
    before_m: Array,
    after_m: Array,
    cell_m: float,
    min_drop_m: float = 0.0015,
    min_height_m: float = 0.0005,
) -> tuple[float, float]:
    """The paper's press-effect measures (sec. 4): affected area and mean height drop.

    A cell is affected when its height dropped by at least ``min_drop_m`` and it holds dough
    (``>= min_height_m``) both before and after (so a rim that merely slid is not counted).

    Args:
        before_m: heights before the press.
        after_m: heights after, same grid.
        cell_m: cell size.
        min_drop_m: the smallest visible drop (paper: 1.5 mm).
        min_height_m: dough presence threshold (paper: 0.5 mm).

    Returns:
        (A_press in m^2, |dz_avg| in m; 0 when no cell is affected).
    """
    d = after_m - before_m
    hit = (d <= -min_drop_m) & (after_m >= min_height_m) & (before_m >= min_height_m)
    n = int(hit.sum())
    if n == 0:
        return 0.0, 0.0
    return n * cell_m * cell_m, float(-d[hit].mean())


def greedy_flatten(
    dough: Dough, threshold_m: float = 0.025, max_presses: int = 200
) -> list[PressEffect]:
    """Ground-truth Greedy (paper Alg. 2) on the true height field, in place.

    Press the highest cell, yaw along the principal axis (``press_yaw_rad``), until the height is at
    most ``threshold_m`` or ``max_presses`` presses were made.

    Returns:
        The presses made, in order.
    """
    effects: list[PressEffect] = []
    while dough.height_m() > threshold_m and len(effects) < max_presses:
        xy = dough.highest_xy_m()
        effects.append(dough.press(xy, press_yaw_rad(dough, xy)))
    return effects


def greedy_presses_to_flat(dough: Dough, threshold_m: float = 0.025, max_presses: int = 200) -> int:
    """Presses ground-truth Greedy needs to bring a copy of ``dough`` to ``threshold_m``.

    Returns:
        The number of presses, or -1 when it was not flat after ``max_presses``.
    """
    d = dough.copy()
    n = len(greedy_flatten(d, threshold_m, max_presses))
    return n if d.height_m() <= threshold_m else -1


def sample_press_effects(
    params: DoughParams,
    rng: np.random.Generator,
    n_doughs: int = 20,
    presses_per_dough: int = 20,
    p_highest: float = 0.5,
    hand: HandParams | None = None,
) -> tuple[Array, Array, Array]:
    """Press random doughs and measure each press as the paper's Fig. 3 does.

    Each dough is pressed until flat or ``presses_per_dough`` times; each press goes to the highest
    point with probability ``p_highest``, else to a uniformly drawn dough cell, yaw along the spine.
    A press the model's grid cannot hold ends that dough (the others are unaffected).

    Args:
        params: dough parameters.
        rng: the only source of randomness.
        n_doughs: doughs to make.
        presses_per_dough: most presses per dough.
        p_highest: share of presses at the highest point.
        hand: the hand (the default hand when None).

    Returns:
        (initial height at the press point, affected area, mean height drop), one entry per press.
    """
    z, area, drop = [], [], []
    for _ in range(n_doughs):
        dough = Dough.random(params, rng, hand)
        for _ in range(presses_per_dough):
            if dough.height_m() <= 0.025:
                break
            if rng.uniform() < p_highest:
                xy = dough.highest_xy_m()
            else:
                i, j = np.nonzero(dough.h_m > 0.0005)
                k = int(rng.integers(i.size))
                xy = (float(dough.x_m[j[k]]), float(dough.y_m[i[k]]))
            before = dough.h_m.copy()
            try:
                effect = dough.press(xy, press_yaw_rad(dough, xy))
            except InputError:
                break  # the grid cannot hold this press (a wide flow at the rim): next dough
            a, d = press_effect_metrics(before, dough.h_m, params.cell_m)
            z.append(effect.initial_height_m)
            area.append(a)
            drop.append(d)
    return np.array(z), np.array(area), np.array(drop)
