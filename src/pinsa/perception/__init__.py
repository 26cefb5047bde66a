"""Perception (paper 3.1, 4, 5): segment the dough from a depth cloud and measure it.

``segment_dough`` (board frame, ROI, RANSAC board plane, points above it) -> ``DoughCloud``;
``measure`` -> ``DoughState`` (robust height, highest point, footprint centroid and spine);
``height_map`` (direct binning or the paper's Delaunay path) for the press analysis and the
predictor. ``synthetic`` renders test clouds; ``io`` reads and writes clouds and extrinsics.
"""

from pinsa.perception.heightmap import (
    PREDICTOR_GRID,
    PRESS_GRID,
    GridSpec,
    cell_centers,
    height_map,
    predictor_height_map,
    press_height_map,
)
from pinsa.perception.measure import measure
from pinsa.perception.segment import segment_dough

__all__ = [
    "PREDICTOR_GRID",
    "PRESS_GRID",
    "GridSpec",
    "cell_centers",
    "height_map",
    "measure",
    "predictor_height_map",
    "press_height_map",
    "segment_dough",
]
