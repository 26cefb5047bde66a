"""Ctrl-C in ``pinsa bench`` (and ``pinsa collect``): one and two SIGINTs sent to the process group.

A terminal's Ctrl-C goes to every process of the foreground group, workers included; so does
``os.killpg`` here. Each trial starts the command in a session of its own, waits until the first
episode is saved, sends the signals, and measures the time to exit, the exit code, the episodes
saved, the processes of the session still alive after it, and whether ``--resume`` then ends
with the rows of an uninterrupted run (``wall_s`` aside).

Used by ``tests/bench/test_bench_interrupt.py`` and by the reliability suite
(``interrupt_cases``: RELIABILITY.md's rows).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: Short episodes: three presses each.
SHORT_STATION = "[task]\nmax_presses = 3\n"
#: One Ctrl-C: running episodes get the executor's grace (2 s), then are abandoned.
ONE_LIMIT_S = 5.0
#: A second Ctrl-C: out at once (ignoring it would take the rest of the grace, 1.5 s, or more).
TWO_LIMIT_S = 1.0
#: The second Ctrl-C comes this long after the first: inside the 2 s grace, while episodes that
#: were queued behind the running ones could be starting (what hung before the fix).
GAP_S = 0.5
#: After the command exits, its session may take this long to empty (the resource tracker
#: leaves when its pipe closes).
SETTLE_S = 3.0


def pinsa(*args: str) -> list[str]:
    """``pinsa ARGS`` through this Python."""
    return [sys.executable, "-m", "pinsa.cli", *args]


def bench_cmd(out: Path, station: Path, *extra: str, seeds: int = 3) -> list[str]:
    """The tiny bench every trial runs: greedy x ``seeds``, 2 workers, 3 presses an episode."""
    return pinsa(
        "bench",
        "--strategies",
        "greedy",
        "--seeds",
        str(seeds),
        "--workers",
        "2",
        "--timing",
        "paper",
        "--station",
        str(station),
        "--out",
        str(out),
        "--quiet",
        *extra,
    )


def short_station(folder: Path) -> Path:
    """The station file with short episodes, in ``folder``."""
    path = folder / "short.toml"
    path.write_text(SHORT_STATION)
    return path


def session_processes(sid: int) -> list[str]:
    """Live processes of session ``sid`` as "pid command" (psutil if installed, else /proc)."""
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        found = []
        for p in psutil.process_iter(["pid", "cmdline", "status"]):
            try:
                if os.getsid(p.pid) == sid and p.info["status"] != psutil.STATUS_ZOMBIE:
                    found.append(f"{p.pid} {' '.join(p.info['cmdline'] or [])[:100]}")
            except (OSError, psutil.Error):
                continue
        return found
    found = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            stat = Path(f"/proc/{name}/stat").read_text()
            cmdline = Path(f"/proc/{name}/cmdline").read_bytes()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()  # state, ppid, pgrp, session, ...
        if int(fields[3]) == sid and fields[0] not in ("Z", "X"):
            command = cmdline.replace(b"\0", b" ").decode(errors="replace")
            found.append(f"{name} {command[:100]}")
    return found


def journal_rows(out: Path) -> dict[tuple[str, int], Any]:
    """The valid rows of ``out/episodes.jsonl`` (``wall_s`` zeroed), by (strategy, seed)."""
    from pinsa.bench.table1 import JOURNAL_NAME, BenchJournal

    journal = out / JOURNAL_NAME
    if not journal.exists():
        return {}
    settings = json.loads(journal.read_text().splitlines()[0])["settings"]
    _, rows = BenchJournal.open(journal, settings, resume=True)
    return {k: dataclasses.replace(r, wall_s=0.0) for k, r in rows.items()}


def saved_rows(out: Path) -> int:
    """Complete lines after the journal's header (read only: nothing rewritten)."""
    journal = out / "episodes.jsonl"
    if not journal.exists():
        return 0
    return max(0, journal.read_bytes().count(b"\n") - 1)


@dataclass(frozen=True)
class Trial:
    """What one interrupted run did.

    Attributes:
        signals: SIGINTs sent to the process group.
        exit_s: from the last SIGINT to the exit (inf: still running at the limit, then killed).
        returncode: the exit code (None: it had to be killed).
        stderr: everything it wrote on stderr.
        left: processes of its session alive ``SETTLE_S`` after it exited (then killed).
        saved: complete journal lines when it had exited.
    """

    signals: int
    exit_s: float
    returncode: int | None
    stderr: str
    left: list[str]
    saved: int


def interrupt(
    cmd: list[str],
    signals: int,
    ready: Callable[[], bool],
    limit_s: float,
    saved: Callable[[], int] = lambda: 0,
    start_limit_s: float = 120.0,
) -> Trial:
    """Start ``cmd`` in a new session; once ``ready()``, send ``signals`` SIGINTs to its group.

    Raises:
        RuntimeError: the command ended (or never got ready) before the first signal.
    """
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
            preexec_fn=_sigint_as_at_a_terminal,
        )
        try:
            t0 = time.monotonic()
            while not ready():
                if proc.poll() is not None or time.monotonic() - t0 > start_limit_s:
                    err.seek(0)
                    raise RuntimeError(
                        f"{shlex.join(cmd)} ended or stalled before the signal "
                        f"(exit {proc.returncode}): {err.read().decode()[-800:]}"
                    )
                time.sleep(0.05)
            for k in range(signals):
                if k:
                    time.sleep(GAP_S)
                os.killpg(proc.pid, signal.SIGINT)
            t_signal = time.monotonic()
            try:
                proc.wait(timeout=limit_s)
                exit_s = time.monotonic() - t_signal
            except subprocess.TimeoutExpired:
                exit_s = float("inf")
            n_saved = saved()
            left: list[str] = []
            deadline = time.monotonic() + SETTLE_S
            while time.monotonic() < deadline:
                left = session_processes(proc.pid)
                if not left:
                    break
                time.sleep(0.1)
        finally:
            _kill_session(proc)
        err.seek(0)
        text = err.read().decode(errors="replace")
    return Trial(
        signals, exit_s, proc.returncode if exit_s != float("inf") else None, text, left, n_saved
    )


def _sigint_as_at_a_terminal() -> None:
    """In the child: SIGINT handled, as in a terminal's foreground job.

    A shell starts background jobs (``make reliability &``, some CI runners) with SIGINT
    ignored, and a child inherits that; Python then installs no Ctrl-C handler at all.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _kill_session(proc: subprocess.Popen[bytes]) -> None:
    """SIGKILL whatever is left of the command's session (its process group and strays)."""
    with contextlib.suppress(OSError):
        os.killpg(proc.pid, signal.SIGKILL)
    for line in session_processes(proc.pid):
        with contextlib.suppress(OSError):
            os.kill(int(line.split()[0]), signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)


def bench_trial(
    folder: Path, name: str, signals: int, limit_s: float, seeds: int = 3
) -> tuple[Trial, Path]:
    """The tiny bench into ``folder/name`` (emptied first), interrupted with ``signals`` SIGINTs
    once its first episode is saved."""
    out = folder / name
    shutil.rmtree(out, ignore_errors=True)  # a journal left there would look ready at once
    cmd = bench_cmd(out, short_station(folder), seeds=seeds)
    trial = interrupt(cmd, signals, lambda: saved_rows(out) >= 1, limit_s, lambda: saved_rows(out))
    return trial, out


def resume(out: Path, station: Path, seeds: int = 3) -> dict[tuple[str, int], Any]:
    """Run the tiny bench again with ``--resume``; its rows.

    Raises:
        RuntimeError: the resumed run failed.
    """
    cmd = bench_cmd(out, station, "--resume", seeds=seeds)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"--resume failed ({proc.returncode}): {proc.stderr[-800:]}")
    return journal_rows(out)


def reference(folder: Path, seeds: int = 3) -> subprocess.Popen[bytes]:
    """Start the uninterrupted tiny bench into ``folder/reference`` (``journal_rows`` it when
    it is done)."""
    out = folder / "reference"
    shutil.rmtree(out, ignore_errors=True)
    return subprocess.Popen(
        bench_cmd(out, short_station(folder), seeds=seeds),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


#: The table ``interrupt_cases`` fills (time to exit: from the last Ctrl-C).
TABLE_HEADER = (
    "| command | signals | time to exit [s] | exit code | episodes saved | processes left "
    "| resumed to the same results | held |\n|---|---|---|---|---|---|---|---|"
)


def interrupt_cases(folder: Path) -> tuple[list[str], int, int]:
    """One and two Ctrl-C in ``pinsa bench``: RELIABILITY.md's rows, the rows held, all rows.

    A row holds when the exit code is 130, the exit came within ``ONE_LIMIT_S`` (one Ctrl-C) or
    ``TWO_LIMIT_S`` (two) of the last signal, the finished episodes were saved, no process of
    the run was left, and ``--resume`` ended with the rows of an uninterrupted run; one Ctrl-C
    must also have said how to resume.
    """
    seeds = 6  # more episodes than workers and than the old pool's 2 per worker in flight
    folder.mkdir(parents=True, exist_ok=True)
    station = short_station(folder)
    reference(folder, seeds).wait()
    expected = journal_rows(folder / "reference")
    rows: list[str] = []
    held = 0
    for signals, limit_s in ((1, ONE_LIMIT_S), (2, TWO_LIMIT_S)):
        trial, out = bench_trial(folder, f"ctrl_c_{signals}", signals, 60.0, seeds)
        same = resume(out, station, seeds) == expected
        hint = signals > 1 or "--resume" in trial.stderr
        ok = (
            trial.returncode == 130
            and trial.exit_s <= limit_s
            and trial.saved >= 1
            and not trial.left
            and same
            and hint
        )
        held += ok
        command = f"`pinsa bench --strategies greedy --seeds {seeds} --workers 2` (3 presses each)"
        rows.append(
            f"| {command} | {signals} Ctrl-C"
            + (f" {GAP_S} s apart" if signals > 1 else ", after the first episode")
            + f" | {trial.exit_s:.1f} | {trial.returncode} | {trial.saved} of {len(expected)}"
            + f" | {len(trial.left)} | {'yes' if same else 'no'} | {'yes' if ok else 'NO'} |"
        )
    return rows, held, len(rows)
