"""The printed ArUco markers: OpenCV's predefined dictionaries and each marker's image.

The detector (``pinsa.perception.markers``) and the simulated scene's marker textures
(``pinsa.sim.scene``) both draw on these, so a marker is printed and read by one definition. Where
the markers lie is the station layout (``pinsa.station.layout``).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from pinsa.errors import ConfigError, InputError


def dictionary_names() -> list[str]:
    """The predefined ArUco dictionary names this OpenCV build knows, e.g. ``DICT_4X4_50``."""
    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))


def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    """Look up a predefined ArUco dictionary by its OpenCV name.

    Args:
        name: e.g. ``"DICT_4X4_50"`` (the ``[markers] dictionary`` of the station file).

    Raises:
        ConfigError: the name is not a predefined dictionary; the message lists the known ones.
    """
    names = dictionary_names()
    if not isinstance(name, str) or name not in names:
        raise ConfigError(
            f"[markers] dictionary {name!r} is not an OpenCV ArUco dictionary; "
            f"known names: {', '.join(names)}"
        )
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def _check_id(dic: cv2.aruco.Dictionary, dictionary: str, marker_id: int) -> None:
    n = int(dic.bytesList.shape[0])
    if not (0 <= int(marker_id) < n):
        raise ConfigError(
            f"[markers] marker id {marker_id} is not in {dictionary} (ids 0..{n - 1}); "
            "choose a smaller id or a larger dictionary"
        )


def marker_image(
    dictionary: str,
    marker_id: int,
    pixels: int,
    border_bits: int = 1,
    quiet_zone_px: int | None = None,
) -> NDArray[np.uint8]:
    """The marker's printable image: black square with its code, inside a white quiet zone.

    The black square (outer edge of the black border) is ``pixels`` wide and corresponds to the
    marker's physical ``size_m``; around it is a white margin of ``quiet_zone_px`` on every side,
    which the detector needs to find the square against a darker board or table. The returned
    image is therefore ``pixels + 2 * quiet_zone_px`` square, and a texture made from it must span
    ``size_m * image.shape[0] / pixels`` metres, centred on the marker centre, oriented as the
    module docstring says (image ``+u`` along marker ``+x``, image up along ``+y``): row 0 is the
    top of the image and lies towards the marker's ``+y``. In MuJoCo 4.0.1 this is what a
    ``type="2d"`` texture (file or ``MjSpec`` array, rows as returned) on a ``plane`` geom of
    half-size ``size_m * image.shape[0] / pixels / 2`` does with no flip, the geom's frame being
    the marker frame (``tests/perception/test_markers_mujoco.py`` checks it).

    Args:
        dictionary: predefined dictionary name, e.g. ``"DICT_4X4_50"``.
        marker_id: id within the dictionary.
        pixels: side of the black square in pixels; a multiple of ``bits + 2 * border_bits``
            (6 for 4x4 with a 1-bit border) gives equal cells.
        border_bits: width of the black border in cells (the detector expects 1).
        quiet_zone_px: width of the white margin; ``None`` gives one cell, ``pixels`` divided by
            the number of cells, rounded up. Keep it at least half a cell: the edge refinement
            of ``detect_markers`` reads half a cell outside the black square.

    Returns:
        (N, N) uint8 image, 0 = black, 255 = white.

    Raises:
        ConfigError: unknown dictionary or an id outside it.
        InputError: ``pixels``, ``border_bits`` or ``quiet_zone_px`` out of range.

    Example:
        >>> img = marker_image("DICT_4X4_50", 0, 60)
        >>> img.shape, int(img[0, 0]), int(img[10, 10])
        ((80, 80), 255, 0)
    """
    dic = aruco_dictionary(dictionary)
    _check_id(dic, dictionary, marker_id)
    if border_bits < 1:
        raise InputError(f"marker_image: border_bits must be >= 1, got {border_bits}")
    cells = int(dic.markerSize) + 2 * border_bits
    if pixels < cells:
        raise InputError(f"marker_image: pixels must be >= {cells} (one per cell), got {pixels}")
    q = -(-pixels // cells) if quiet_zone_px is None else int(quiet_zone_px)
    if q < 0:
        raise InputError(f"marker_image: quiet_zone_px must be >= 0, got {quiet_zone_px}")
    square = cv2.aruco.generateImageMarker(dic, int(marker_id), int(pixels), borderBits=border_bits)
    out = np.full((pixels + 2 * q, pixels + 2 * q), 255, dtype=np.uint8)
    out[q : q + pixels, q : q + pixels] = square
    return out
