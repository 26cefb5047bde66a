"""RELIABILITY.md: every verb that writes, run on a full disk.

Each case mounts a 1 MiB tmpfs (``FULL``), fills it to leave the free space the case names, and
runs the command in a subprocess. What must hold: exit 2, one ``pinsa: error:`` line on stderr
and no traceback, nothing left in ``FULL`` (no temporary file, no half of an output, no empty
folder) and an older file there unchanged. Where no tmpfs can be mounted (not root, or a container
without the right), the same command runs with an injected ENOSPC instead: in the child,
``os.write`` fails once the case's free space is used up and ``pinsa.atomic.free_bytes`` reports
that free space; the row says which.

``python tests/reliability/disk_full.py`` prints the table.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import itertools
import os
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SRC = Path(__file__).resolve().parents[2] / "src"
FILLER = "filler"
_mounts = itertools.count()


@contextlib.contextmanager
def full_tmpfs(folder: Path, free_bytes: int | None, size: str = "1m") -> Iterator[Path | None]:
    """A tmpfs of ``size`` under ``folder`` filled to leave ``free_bytes``; None if no mount.

    The filler is one file named ``filler`` (``free_bytes`` None: not filled yet, see
    ``fill``); the tmpfs is unmounted on leaving.
    """
    mnt = folder / f"full-{os.getpid()}-{next(_mounts)}"
    mnt.mkdir(parents=True)
    try:
        proc = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
            capture_output=True,
            check=False,
            timeout=30,
        )
    except (OSError, subprocess.TimeoutExpired):
        proc = None
    if proc is None or proc.returncode != 0:
        mnt.rmdir()
        yield None
        return
    try:
        if free_bytes is not None:
            fill(mnt, free_bytes)
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, check=False, timeout=30)
        with contextlib.suppress(OSError):
            mnt.rmdir()


def fill(mnt: Path, free_bytes: int) -> None:
    """Grow ``mnt/filler`` until the file system has about ``free_bytes`` left."""
    st = os.statvfs(mnt)
    free = st.f_bavail * st.f_frsize
    page = st.f_frsize
    need = max(0, free - free_bytes) // page * page
    with open(mnt / FILLER, "ab") as f:
        f.write(b"\0" * need)


def leftovers(mnt: Path, keep: tuple[str, ...] = ()) -> list[str]:
    """Everything in ``mnt`` besides the filler and ``keep``, hidden files included."""
    return sorted(
        str(p.relative_to(mnt))
        for p in mnt.rglob("*")
        if p.name != FILLER and str(p.relative_to(mnt)) not in keep
    )


def fd_path(fd: int) -> str:
    """The file an open descriptor writes to (Linux), or ``""``."""
    try:
        return os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        return ""


def inject_os_error(
    monkeypatch: Any, match: Callable[[str], bool], code: int = errno.ENOSPC, at: str = "write"
) -> list[str]:
    """Make ``os.<at>`` fail with ``code`` for the files whose path ``match`` accepts.

    ``at`` is ``write``, ``fsync`` (both by descriptor) or ``open`` (by path); ``monkeypatch``
    is pytest's (anything with ``setattr``). Returns the list the failed paths are appended to,
    so a test can see the injection was reached.
    """
    hit: list[str] = []
    real = getattr(os, at)

    def fail(path: str) -> None:
        hit.append(path)
        raise OSError(code, os.strerror(code), path)

    if at == "open":

        def fake_open(path: Any, flags: int, *args: Any, **kwargs: Any) -> int:
            if match(os.fspath(path)):
                fail(os.fspath(path))
            return int(real(path, flags, *args, **kwargs))

        monkeypatch.setattr(os, "open", fake_open)
    else:

        def fake(fd: int, *args: Any) -> Any:
            path = fd_path(fd)
            if match(path):
                fail(path)
            return real(fd, *args)

        monkeypatch.setattr(os, at, fake)
    return hit


#: Without a tmpfs, every Python process of the command (spawned workers too) starts with this
#: as its ``sitecustomize``: a disk with ``PINSA_FULL_FREE`` bytes left under ``PINSA_FULL_ROOT``
#: (``os.write`` fails with ENOSPC beyond it, ``pinsa.atomic.free_bytes`` says it).
_INJECT = textwrap.dedent(
    """
    import errno, os
    ROOT = os.environ.get("PINSA_FULL_ROOT")
    if ROOT:
        left = [int(os.environ["PINSA_FULL_FREE"])]
        _write = os.write

        def _under_root(fd):
            try:
                return os.readlink(f"/proc/self/fd/{fd}").startswith(ROOT)
            except OSError:
                return False

        def write(fd, data):
            if _under_root(fd):
                if len(data) > left[0]:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                left[0] -= len(data)
            return _write(fd, data)

        os.write = write
        import pinsa.atomic

        _free = pinsa.atomic.free_bytes

        def free_bytes(folder):
            return left[0] if os.path.abspath(folder).startswith(ROOT) else _free(folder)

        pinsa.atomic.free_bytes = free_bytes
    """
)


@dataclass(frozen=True)
class Case:
    """One command on a full disk.

    Attributes:
        argv: the pinsa arguments; ``{FULL}`` is the full folder, ``{DATA}``/``{SMALL}`` a
            dataset elsewhere (120 and 5 presses).
        free_bytes: what the disk has left.
        old: a file put in ``FULL`` before filling it, which must come out unchanged.
        needs: the words the error line must hold.
    """

    argv: tuple[str, ...]
    free_bytes: int
    needs: str
    old: str | None = None


CASES = (
    Case(("collect", "--presses", "30", "--quiet", "--out", "{FULL}/d.h5"), 300 << 10, "free"),
    Case(
        ("collect", "--presses", "10", "--quiet", "--out", "{FULL}/d.h5"),
        300 << 10,
        "disk full while writing",
        old="d.h5",
    ),
    Case(("run", "--quiet", "--out", "{FULL}/run"), 32 << 10, "not enough free space"),
    Case(
        ("run", "--quiet", "--max-presses", "2", "--out", "{FULL}/run"),
        96 << 10,
        "disk full while writing",
    ),
    Case(("analyze", "{DATA}", "--out", "{FULL}/an"), 32 << 10, "not enough free space"),
    Case(("analyze", "{SMALL}", "--out", "{FULL}/an"), 80 << 10, "disk full while writing"),
    Case(("train", "{DATA}", "--out", "{FULL}/m.pt"), 32 << 10, "not enough free space"),
    Case(
        ("train", "{DATA}", "--model", "mlp", "--epochs", "1", "--quiet", "--out", "{FULL}/m.pt"),
        80 << 10,
        "disk full while writing",
    ),
    Case(
        # room for the model (619 KiB), not for all three files: model.pt lands alone (train
        # writes its three files one by one)
        ("train", "{DATA}", "--model", "mlp", "--epochs", "1", "--quiet", "--out", "{FULL}/m.pt"),
        660 << 10,
        "disk full while writing",
    ),
    Case(("capture", "--out", "{FULL}/c.npy"), 300 << 10, "not enough free space"),
    Case(("record", "--frames", "5", "--out", "{FULL}/r.npz"), 300 << 10, "not enough free space"),
    Case(("calibrate", "--out", "{FULL}/cal.json"), 0, "full"),
    Case(("station", "--out", "{FULL}/station.toml"), 0, "full"),
    Case(
        ("bench", "--strategies", "greedy", "--seeds", "1", "--out", "{FULL}/b"),
        32 << 10,
        "free",
    ),
)


def _datasets(folder: Path) -> dict[str, Path]:
    from pinsa.learning.collect import CollectJob, run_collect

    data, small = folder / "data.h5", folder / "small.h5"
    if not data.exists():
        run_collect(CollectJob(out_path=data, presses=120, seed=11, backend="model"))
    if not small.exists():
        run_collect(CollectJob(out_path=small, presses=5, seed=2, backend="model"))
    return {"{DATA}": data, "{SMALL}": small}


def _old_file(path: Path) -> None:
    """An older file of the kind the command writes (a 2-press dataset for .h5)."""
    if path.suffix != ".h5":
        path.write_bytes(b"an older file\n")
        return
    from pinsa.learning.collect import CollectJob, run_collect

    with tempfile.TemporaryDirectory() as tmp:
        # collected elsewhere: the whole first dough is committed before it is cut to 2
        made = run_collect(CollectJob(out_path=Path(tmp) / "old.h5", presses=2, backend="model"))
        path.write_bytes(made.path.read_bytes())


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_case(
    case: Case, folder: Path, data: dict[str, Path], inject: bool = False
) -> tuple[str, bool]:
    """Run one case (``inject``: with an injected ENOSPC even where a tmpfs mounts).

    Returns:
        The table row, and whether the case held.
    """
    env = {**os.environ, "PYTHONPATH": str(SRC), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    with contextlib.ExitStack() as stack:
        mounted = None if inject else stack.enter_context(full_tmpfs(folder, None))
        injected = mounted is None
        mnt = Path(stack.enter_context(tempfile.TemporaryDirectory(dir=folder)))
        if mounted is not None:
            mnt = mounted
        if case.old is not None:
            _old_file(mnt / case.old)
        if not injected:
            fill(mnt, case.free_bytes)
        before = _digest(mnt / case.old) if case.old is not None else None
        argv = [_fill_in(a, mnt, data) for a in case.argv]
        if injected:
            site = Path(stack.enter_context(tempfile.TemporaryDirectory(dir=folder)))
            (site / "sitecustomize.py").write_text(_INJECT)
            env |= {
                "PYTHONPATH": f"{site}{os.pathsep}{SRC}",
                "PINSA_FULL_ROOT": str(mnt),
                "PINSA_FULL_FREE": str(case.free_bytes),
            }
        cmd = [sys.executable, "-m", "pinsa.cli", *argv]
        try:
            proc = subprocess.run(
                cmd, capture_output=True, text=True, env=env, check=False, timeout=600
            )
            rc, err = proc.returncode, proc.stderr
        except subprocess.TimeoutExpired:
            rc, err = -1, "timed out after 600 s"
        left = leftovers(mnt, keep=(case.old,) if case.old else ())
        unchanged = case.old is None or (
            (mnt / case.old).exists() and _digest(mnt / case.old) == before
        )
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("collect:", "\r"))]
    errors = [ln for ln in lines if ln.startswith("pinsa: error:")]
    message = errors[0][len("pinsa: error: ") :] if errors else (lines[-1] if lines else "")
    held = (
        rc == 2
        and len(errors) == 1
        and "Traceback" not in err
        and case.needs in message
        and not left
        and unchanged
    )
    shown = " ".join(a.replace(str(mnt), "FULL") for a in argv)
    for key, path in data.items():
        shown = shown.replace(str(path), "D.h5" if key == "{DATA}" else "D5.h5")
    how = "injected ENOSPC" if injected else "tmpfs"
    what = message.replace(str(mnt), "FULL").replace("|", "/")
    if len(what) > 170:
        what = what[:167] + "..."
    old = f"; old {case.old} {'unchanged' if unchanged else '**changed**'}" if case.old else ""
    row = (
        f"| `pinsa {shown}` ({how}, {_kib(case.free_bytes)} free) | {what}{old} | {rc} | "
        f"{', '.join(left) or 'none'} | {'yes' if held else '**no**'} |"
    )
    return row, held


def _kib(n: int) -> str:
    return f"{n >> 10} KiB"


def _fill_in(arg: str, mnt: Path, data: dict[str, Path]) -> str:
    arg = arg.replace("{FULL}", str(mnt))
    for key, path in data.items():
        arg = arg.replace(key, str(path))
    return arg


def disk_full_cases(folder: Path, inject: bool = False) -> tuple[list[str], int, int]:
    """Run every case in ``folder``; return the table rows, the rows that held, and all rows.

    Rows: ``| command | what happened | exit | leftovers | held |``. ``inject``: every case
    with an injected ENOSPC, as where no tmpfs can be mounted.
    """
    folder.mkdir(parents=True, exist_ok=True)
    data = _datasets(folder)
    rows: list[str] = []
    held = 0
    for case in CASES:
        row, ok = run_case(case, folder, data, inject)
        rows.append(row)
        held += ok
    return rows, held, len(CASES)


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        rows, n_held, total = disk_full_cases(Path(tmp), inject="--inject" in sys.argv)
    print("| command | what happened | exit | leftovers | held |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\n**{n_held} of {total} held.**")
