"""Run every ``benchmarks/bench_*.py`` and write their Markdown sections into BENCHMARKS.md.

Usage: ``make bench`` (or ``python benchmarks/run_all.py --out BENCHMARKS.md [--only NAME ...]``).
With ``--only``, the named sections are replaced and the others kept from the existing file.
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import machine

# isort: split
import argparse
import datetime
import importlib.util
import re
import sys
import time
import types
from pathlib import Path

HERE = Path(__file__).resolve().parent
MARK = "<!-- bench:{} -->"


def load(name: str) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def sections_of(text: str) -> dict[str, str]:
    """The ``<!-- bench:NAME -->`` sections of an existing BENCHMARKS.md."""
    parts = re.split(r"<!-- bench:(\S+) -->\n", text)
    return {parts[i]: parts[i + 1].rstrip() + "\n" for i in range(1, len(parts) - 1, 2)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="BENCHMARKS.md")
    parser.add_argument("--only", nargs="*", default=None, help="bench names, e.g. bench_dough")
    args = parser.parse_args()
    names = sorted(p.stem for p in HERE.glob("bench_*.py"))
    chosen = args.only or names
    unknown = sorted(set(chosen) - set(names))
    if unknown:
        print(f"run_all: unknown benchmark {unknown}; known: {', '.join(names)}", file=sys.stderr)
        return 2
    out = Path(args.out)
    sections = sections_of(out.read_text()) if out.exists() and args.only else {}
    failed = []
    for name in chosen:
        print(f"== {name}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            body = load(name).run()
        except Exception as exc:  # one broken benchmark must not hide the others
            failed.append(name)
            body = f"## {name}\n\nFAILED: {type(exc).__name__}: {exc}\n"
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
        sections[name] = (
            body.rstrip()
            + f"\n\n_{stamp}, {time.perf_counter() - t0:.0f} s; machine: {machine()}; "
            f"command: `make bench` (or `python benchmarks/run_all.py --only {name}`)._\n"
        )
    head = (
        "# Benchmarks\n\nSpeed and quality figures, made by `make bench` "
        "(`benchmarks/run_all.py`). Timings are medians over repeats on a shared, noisy machine; "
        "compare ratios measured side by side in one run, not absolute times across runs.\n\n"
    )
    body = "\n".join(MARK.format(k) + "\n" + sections[k] for k in sorted(sections))
    tmp = out.with_suffix(".tmp")
    tmp.write_text(head + body)
    tmp.replace(out)
    print(f"wrote {out}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
