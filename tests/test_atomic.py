"""Atomic writes leave either the old file or the new one, never a torn one."""

from __future__ import annotations

import json

import pytest

from pinsa.atomic import write_bytes_atomic, write_json_atomic


def test_json_round_trip_and_no_temp_files_left(tmp_path):
    write_json_atomic(tmp_path / "a" / "x.json", {"k": [1, 2]})
    assert json.loads((tmp_path / "a" / "x.json").read_text()) == {"k": [1, 2]}
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["x.json"]


def test_a_failed_write_keeps_the_old_content(tmp_path):
    target = tmp_path / "x.json"
    write_json_atomic(target, {"v": 1})
    with pytest.raises(ValueError):
        write_json_atomic(target, {"v": float("nan")})  # not valid JSON: refused before writing
    assert json.loads(target.read_text()) == {"v": 1}
    write_bytes_atomic(target, b"{}")
    assert target.read_bytes() == b"{}"
    assert len(list(tmp_path.iterdir())) == 1
