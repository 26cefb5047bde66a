"""Writing TOML: the one writer of station files, dough model files and the tests' documents.

Python reads TOML (``tomllib``) but does not write it. ``tomli-w`` would, but it puts every
element of an array on a line of its own, and a station file (``pinsa station``) is read by
people: its ~40 arrays (the ROI, poses, the lens, the hand) stay on one line each here, and the
tables come in the order given, each table's plain keys before its sub-tables.

Example:
    >>> import tomllib
    >>> text = dumps({"task": {"roi_m": (-0.2, 0.2), "name": "a b", "sub": {"k": 1}}})
    >>> print(text)
    [task]
    roi_m = [-0.2, 0.2]
    name = "a b"
    <BLANKLINE>
    [task.sub]
    k = 1
    <BLANKLINE>
    >>> tomllib.loads(text)["task"]["sub"]
    {'k': 1}
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def key(name: str) -> str:
    """A TOML key: bare where it may be, else a quoted string."""
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name, ensure_ascii=False)


def value(v: Any) -> str:
    """A TOML value on one line: booleans, numbers (nan and inf too), strings, arrays, tables.

    Floats keep their ``repr``, so a file read back gives every value bit for bit.

    Raises:
        TypeError: a value TOML has no form for (None, say).
    """
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        # JSON's escapes (\", \\, \n, \uXXXX...) are TOML's basic-string escapes
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _table(name: str, table: Mapping[str, Any], out: list[str]) -> None:
    out.append(f"[{name}]")
    subtables = []
    for k, v in table.items():
        if isinstance(v, Mapping) and v:
            subtables.append((k, v))
        else:
            out.append(f"{key(k)} = {value(v)}")
    out.append("")
    for k, v in subtables:
        _table(f"{name}.{key(k)}", v, out)


def dumps(doc: Mapping[str, Any], header: str = "") -> str:
    """The TOML text of ``doc``: its plain keys first, then one ``[table]`` per mapping.

    Args:
        doc: keys to values; a mapping value is a table, a mapping in a table a sub-table.
        header: comment lines to start the file with (each gets its ``#``).
    """
    out = [f"# {line}".rstrip() for line in header.splitlines()]
    if out:
        out.append("")
    plain = [(k, v) for k, v in doc.items() if not isinstance(v, Mapping)]
    out.extend(f"{key(k)} = {value(v)}" for k, v in plain)
    if plain:
        out.append("")
    for k, v in doc.items():
        if isinstance(v, Mapping):
            _table(key(k), v, out)
    return "\n".join(out)
