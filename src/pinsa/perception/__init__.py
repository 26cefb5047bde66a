"""Perception (paper 3.1, 4, 5): segment the dough from a depth cloud and measure it.

``segment_dough`` (board frame, ROI, RANSAC board plane, points above it) -> ``DoughCloud``;
``measure`` -> ``DoughState`` (robust height, highest point, footprint centroid and spine);
``height_map`` (direct binning or the paper's Delaunay path) for the press analysis and the
predictor. ``pixels`` finds the pixels of a fixed camera that can see the ROI (once per
calibration); ``fusion`` fuses a scan's burst of frames per pixel; ``io`` reads and writes
clouds and extrinsics. The synthetic clouds and marker images the tests check it on are
``pinsa.testing``'s.
"""

from pinsa.perception.fusion import FusedDepth, fuse_depths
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
from pinsa.perception.pixels import RoiPixels, roi_box_pixels
from pinsa.perception.segment import segment_dough

__all__ = [
    "PREDICTOR_GRID",
    "PRESS_GRID",
    "FusedDepth",
    "GridSpec",
    "RoiPixels",
    "cell_centers",
    "fuse_depths",
    "height_map",
    "measure",
    "predictor_height_map",
    "press_height_map",
    "roi_box_pixels",
    "segment_dough",
]
