import json

import numpy as np
import pytest

from pinsa.errors import InputError
from pinsa.perception.io import read_cloud, read_extrinsics, write_extrinsics, write_ply

PTS = np.array([[0.1, -0.2, 0.9], [0.0, 0.05, 1.25], [-0.3, 0.2, 0.75]], dtype=np.float32)


def header(fmt, n, props="property float x\nproperty float y\nproperty float z\n", extra=""):
    return (f"ply\nformat {fmt} 1.0\ncomment test\n{extra}element vertex {n}\n{props}").encode()


@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip(tmp_path, binary):
    write_ply(tmp_path / "c.ply", PTS, binary=binary)
    got = read_cloud(tmp_path / "c.ply")
    assert got.dtype == np.float32 and got.shape == (3, 3)
    np.testing.assert_array_equal(got, PTS)


def test_write_ply_drops_invalid_points_and_flattens_organised_clouds(tmp_path):
    cloud = np.zeros((2, 3, 3), np.float32)
    cloud[0, 0] = PTS[0]
    cloud[1, 2] = PTS[1]
    cloud[1, 1] = [np.nan, 0.0, 1.0]
    write_ply(tmp_path / "c.ply", cloud)
    np.testing.assert_array_equal(read_cloud(tmp_path / "c.ply"), PTS[:2])
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic write left no temporary behind


def test_binary_big_endian_with_extra_properties_and_elements(tmp_path):
    props = (
        "property double x\nproperty uchar red\nproperty double y\nproperty double z\n"
        "property float intensity\n"
    )
    dtype = np.dtype([("x", ">f8"), ("red", "u1"), ("y", ">f8"), ("z", ">f8"), ("i", ">f4")])
    rec = np.zeros(3, dtype)
    rec["x"], rec["y"], rec["z"], rec["red"] = PTS[:, 0], PTS[:, 1], PTS[:, 2], 200
    # A scalar-only element before the vertices and a face list after them.
    before = np.zeros(2, np.dtype([("a", ">i4"), ("b", ">i2")]))
    data = (
        header(
            "binary_big_endian", 3, props, "element camera 2\nproperty int a\nproperty short b\n"
        )
        + b"element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        + before.tobytes()
        + rec.tobytes()
        + bytes([3])
        + np.array([0, 1, 2], ">i4").tobytes()
    )
    (tmp_path / "c.ply").write_bytes(data)
    np.testing.assert_allclose(read_cloud(tmp_path / "c.ply"), PTS, rtol=1e-7)


def test_ascii_with_colours_and_a_leading_element(tmp_path):
    props = "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
    body = "7 7\n" + "".join(f"{x} {y} {z} 255\n" for x, y, z in PTS.tolist()) + "3 0 1 2\n"
    text = header("ascii", 3, props, "element meta 1\nproperty int a\nproperty int b\n")
    text += b"element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    (tmp_path / "c.ply").write_bytes(text + body.encode())
    np.testing.assert_allclose(read_cloud(tmp_path / "c.ply"), PTS)


@pytest.mark.parametrize("shape", [(5, 3), (4, 6, 3)])
def test_npy_round_trip(tmp_path, shape):
    arr = np.random.default_rng(0).random(shape)
    np.save(tmp_path / "c.npy", arr)
    got = read_cloud(tmp_path / "c.npy")
    assert got.shape == shape
    np.testing.assert_array_equal(got, arr)


def ply_cases():
    good = header("binary_little_endian", 3) + b"end_header\n" + PTS.tobytes()
    return {
        "not ply": (b"plx\nformat ascii 1.0\nend_header\n", "not a PLY file"),
        "no end": (b"ply\nformat ascii 1.0\nelement vertex 1\n", "no 'end_header'"),
        "format": (b"ply\nformat binary_middle_endian 1.0\nend_header\n", "unsupported format"),
        "no format": (b"ply\nelement vertex 0\nend_header\n", "no 'format' line"),
        "element": (b"ply\nformat ascii 1.0\nelement vertex many\nend_header\n", "bad element"),
        "property": (header("ascii", 1, "property float\n") + b"end_header\n", "bad property"),
        "type": (header("ascii", 1, "property quad x\n") + b"end_header\n", "bad property"),
        "orphan": (b"ply\nformat ascii 1.0\nproperty float x\nend_header\n", "before any element"),
        "junk": (b"ply\nformat ascii 1.0\nbanana\nend_header\n", "unknown line"),
        "no vertex": (b"ply\nformat ascii 1.0\nelement face 0\nend_header\n", "no 'vertex'"),
        "no z": (
            header("ascii", 1, "property float x\nproperty float y\n") + b"end_header\n0 0\n",
            "no z property",
        ),
        "truncated": (good[:-5], "truncated PLY"),
        "short ascii": (header("ascii", 3) + b"end_header\n0 0 1\n", "expected 3 vertices"),
        "text": (header("ascii", 1) + b"end_header\n0 zero 1\n", "corrupt PLY"),
        "columns": (header("ascii", 2) + b"end_header\n0 0 1 5\n0 0\n", "corrupt PLY"),
        "list first": (
            b"ply\nformat binary_little_endian 1.0\nelement face 1\n"
            b"property list uchar int vertex_indices\nelement vertex 1\nproperty float x\n"
            b"property float y\nproperty float z\nend_header\n",
            "list properties before the vertices",
        ),
        "vertex list": (
            header(
                "ascii",
                1,
                "property float x\nproperty float y\nproperty float z\nproperty list uchar int n\n",
            )
            + b"end_header\n0 0 1 0\n",
            "list properties on PLY vertices",
        ),
        "binary header": (b"ply\nformat ascii 1.0\n\xff\xfe\nend_header\n", "not ASCII"),
    }


@pytest.mark.parametrize("case", list(ply_cases()))
def test_bad_ply_files_name_the_file_and_the_problem(tmp_path, case):
    data, match = ply_cases()[case]
    path = tmp_path / "bad.ply"
    path.write_bytes(data)
    with pytest.raises(InputError, match=match) as info:
        read_cloud(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_bad_npy_files(tmp_path):
    cases = {
        "ints.npy": (np.zeros((4, 3), np.int16), "dtype int16"),
        "flat.npy": (np.zeros((4, 2)), "shape"),
        "objects.npy": (np.array([{"a": 1}], dtype=object), "corrupt"),
    }
    for name, (arr, match) in cases.items():
        np.save(tmp_path / name, arr, allow_pickle=True)
        with pytest.raises(InputError, match=match):
            read_cloud(tmp_path / name)
    (tmp_path / "junk.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(InputError, match="corrupt"):
        read_cloud(tmp_path / "junk.npy")


def test_missing_and_unknown_cloud_files(tmp_path):
    for name in ("none.ply", "none.npy"):
        with pytest.raises(InputError, match="not found"):
            read_cloud(tmp_path / name)
    (tmp_path / "c.pcd").write_text("x")
    with pytest.raises(InputError, match=r"unknown cloud format '\.pcd'"):
        read_cloud(tmp_path / "c.pcd")
    with pytest.raises(InputError, match="directory"):
        read_cloud(tmp_path.joinpath("d.ply").mkdir() or tmp_path / "d.ply")


def test_extrinsics_round_trip(tmp_path):
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 0.7]
    write_extrinsics(tmp_path / "T.json", T)
    np.testing.assert_array_equal(read_extrinsics(tmp_path / "T.json"), T)
    assert json.loads((tmp_path / "T.json").read_text())["T_board_camera"][0][3] == 0.5


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{not json", "not valid JSON"),
        ("[[1, 0, 0, 0]]", "JSON object"),
        ('{"T_camera_board": []}', "T_board_camera"),
        ('{"T_board_camera": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}', "4x4"),
        ('{"T_board_camera": "eye"}', "4x4"),
        ('{"T_board_camera": [[1, 0, 0, NaN], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}', "NaN"),
        (
            '{"T_board_camera": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}',
            "rotation",
        ),
        (
            '{"T_board_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 1]]}',
            "last row",
        ),
    ],
)
def test_bad_extrinsics_name_the_file(tmp_path, text, match):
    path = tmp_path / "T.json"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        read_extrinsics(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_missing_extrinsics(tmp_path):
    with pytest.raises(InputError, match="extrinsics file not found"):
        read_extrinsics(tmp_path / "T.json")
