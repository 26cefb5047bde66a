"""Point clouds and extrinsics on disk: .ply (ASCII, binary LE/BE) and .npy clouds, JSON extrinsics.

Every malformed input raises ``InputError`` naming the file and what is wrong with it. Writers
are atomic (a temporary file in the same folder, then a rename), so a crash never leaves half a
file behind.

Example:
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> write_ply(d / "c.ply", np.array([[0.0, 0.5, 0.75], [0.0, 0.0, 0.0]], np.float32))
    >>> read_cloud(d / "c.ply").tolist()  # the invalid (0, 0, 0) point is not written
    [[0.0, 0.5, 0.75]]
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.atomic import write_bytes_atomic
from pinsa.errors import InputError
from pinsa.geometry import check_transform

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}
_MAX_HEADER_BYTES = 1 << 16


def _read_bytes(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a {what}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None


class _Element:
    """One ``element`` of a PLY header: its name, count and (name, type) properties."""

    def __init__(self, name: str, count: int) -> None:
        self.name = name
        self.count = count
        self.props: list[tuple[str, str]] = []
        self.has_list = False


def _parse_header(path: Path, data: bytes) -> tuple[str, list[_Element], int]:
    end = data.find(b"end_header", 0, _MAX_HEADER_BYTES)
    if not data.startswith(b"ply"):
        raise InputError(f"{path}: not a PLY file (it does not start with 'ply')")
    if end < 0:
        raise InputError(f"{path}: bad PLY header: no 'end_header' line")
    nl = data.find(b"\n", end)
    body_start = len(data) if nl < 0 else nl + 1
    try:
        lines = data[:end].decode("ascii").splitlines()[1:]
    except UnicodeDecodeError:
        raise InputError(f"{path}: bad PLY header: not ASCII text") from None
    fmt = ""
    elements: list[_Element] = []
    for line in lines:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            if len(words) != 3 or words[1] not in _FORMATS:
                raise InputError(f"{path}: bad PLY header: unsupported format line {line!r}")
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not re.fullmatch(r"\d+", words[2]):
                raise InputError(f"{path}: bad PLY header: bad element line {line!r}")
            elements.append(_Element(words[1], int(words[2])))
        elif words[0] == "property":
            if not elements:
                raise InputError(f"{path}: bad PLY header: property before any element")
            if len(words) == 5 and words[1] == "list":
                elements[-1].has_list = True
                elements[-1].props.append((words[4], "list"))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1].props.append((words[2], _PLY_TYPES[words[1]]))
            else:
                raise InputError(f"{path}: bad PLY header: bad property line {line!r}")
        else:
            raise InputError(f"{path}: bad PLY header: unknown line {line!r}")
    if not fmt:
        raise InputError(f"{path}: bad PLY header: no 'format' line")
    return fmt, elements, body_start


def _read_ply(path: Path) -> NDArray[np.float32]:
    data = _read_bytes(path, "PLY cloud")
    fmt, elements, start = _parse_header(path, data)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise InputError(f"{path}: the PLY file has no 'vertex' element")
    k = names.index("vertex")
    vertex = elements[k]
    props = [p for p, _ in vertex.props]
    missing = [c for c in ("x", "y", "z") if c not in props]
    if missing:
        raise InputError(f"{path}: the PLY vertices have no {'/'.join(missing)} property")
    if vertex.has_list:
        raise InputError(f"{path}: list properties on PLY vertices are not supported")
    n = vertex.count
    if fmt == "ascii":
        text = data[start:].decode("ascii", errors="replace").splitlines()
        skip = sum(e.count for e in elements[:k])  # elements before the vertices: one per line
        rows = text[skip : skip + n]
        if len(rows) < n:
            raise InputError(f"{path}: truncated PLY: expected {n} vertices, found {len(rows)}")
        tokens = [row.split() for row in rows]
        try:
            if any(len(t) != len(props) for t in tokens):
                raise ValueError("wrong number of values")
            table = np.array(tokens, dtype=np.float64).reshape(n, len(props))
        except ValueError:
            raise InputError(
                f"{path}: corrupt PLY: vertex lines must hold {len(props)} numbers each"
            ) from None
        cols = [table[:, props.index(c)] for c in ("x", "y", "z")]
        return np.column_stack(cols).astype(np.float32)
    order = _FORMATS[fmt]
    offset = start
    for e in elements[:k]:
        if e.has_list:
            raise InputError(
                f"{path}: PLY element '{e.name}' with list properties before the vertices is "
                "not supported"
            )
        offset += e.count * int(sum(np.dtype(t).itemsize for _, t in e.props))
    dtype = np.dtype([(p, order + t) for p, t in vertex.props])
    need = offset + n * dtype.itemsize
    if len(data) < need:
        raise InputError(
            f"{path}: truncated PLY: {n} vertices need {need} bytes, the file has {len(data)}"
        )
    records: Any = np.frombuffer(data, dtype=dtype, count=n, offset=offset)
    return np.column_stack([records[c] for c in ("x", "y", "z")]).astype(np.float32)


def _read_npy(path: Path) -> NDArray[np.floating]:
    if not path.exists():
        raise InputError(f"{path}: cloud not found")
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path}: corrupt .npy file ({exc})") from None
    if not isinstance(arr, np.ndarray):
        raise InputError(f"{path}: expected one array, got an archive of several")
    if not np.issubdtype(arr.dtype, np.floating):
        raise InputError(f"{path}: the cloud must hold float metres, got dtype {arr.dtype}")
    if arr.ndim not in (2, 3) or arr.shape[-1] != 3:
        raise InputError(f"{path}: the cloud must have shape (N, 3) or (H, W, 3), got {arr.shape}")
    return arr


def read_cloud(path: str | Path) -> NDArray[np.floating]:
    """Read a camera-frame point cloud.

    Args:
        path: a ``.ply`` file (ASCII or binary, vertex ``x y z``; other properties and elements
            are ignored) or a ``.npy`` file holding an (N, 3) or (H, W, 3) float array.

    Returns:
        The points in metres: (N, 3) float32 from PLY, the stored array from .npy.

    Raises:
        InputError: missing file, unknown extension, bad header, truncated or corrupt data,
            wrong dtype or shape.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".ply":
        return _read_ply(path)
    if suffix == ".npy":
        return _read_npy(path)
    raise InputError(f"{path}: unknown cloud format {suffix or '(none)'!r}; use .ply or .npy")


def write_ply(path: str | Path, points_m: ArrayLike, *, binary: bool = True) -> None:
    """Write points as a PLY file with float ``x y z`` vertices, dropping invalid (0 or NaN) ones.

    Args:
        path: destination; folders are created.
        points_m: (N, 3) or (H, W, 3) points.
        binary: binary little-endian (default) or ASCII.

    Raises:
        InputError: the points are not an (..., 3) array.
    """
    pts = np.asarray(points_m, dtype=np.float32)
    if pts.ndim not in (2, 3) or pts.shape[-1] != 3:
        raise InputError(f"write_ply: points must have shape (N, 3) or (H, W, 3), got {pts.shape}")
    pts = pts.reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1) & np.any(pts != 0, axis=1)]
    fmt = "binary_little_endian" if binary else "ascii"
    header = (
        f"ply\nformat {fmt} 1.0\ncomment pinsa camera-frame cloud, metres\n"
        f"element vertex {pts.shape[0]}\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n"
    ).encode("ascii")
    if binary:
        body = pts.astype("<f4").tobytes()
    else:
        body = "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in pts.tolist()).encode("ascii")
    write_bytes_atomic(path, header + body)


def read_extrinsics(path: str | Path) -> NDArray[np.float64]:
    """Read ``{"T_board_camera": [[...] x 4]}`` and check it is a rigid transform.

    Raises:
        InputError: missing or unreadable file, invalid JSON, no ``T_board_camera`` key, or a
            matrix that is not a finite 4x4 rigid transform.
    """
    path = Path(path)
    raw = _read_bytes(path, "extrinsics file")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or "T_board_camera" not in doc:
        raise InputError(f'{path}: expected a JSON object with a "T_board_camera" 4x4 matrix')
    return check_transform(doc["T_board_camera"], f"{path}: T_board_camera")


def write_extrinsics(path: str | Path, T_board_camera: ArrayLike) -> None:
    """Write ``{"T_board_camera": 4x4}`` as JSON (checked first).

    Raises:
        InputError: the matrix is not a rigid transform.
    """
    T = check_transform(T_board_camera, "write_extrinsics: T_board_camera")
    text = json.dumps({"T_board_camera": T.tolist()}, indent=2) + "\n"
    write_bytes_atomic(path, text.encode("utf-8"))
