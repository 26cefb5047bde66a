"""Where episodes run: in this process or in a pool of spawned processes, under one Ctrl-C policy.

The policy, the same for every parallel run in pinsa (``pinsa bench``, the benchmarks, the
reliability suite):

1. The first Ctrl-C stops dispatching. Items already running get ``grace_s`` to finish (their
   results are yielded as usual); the rest are abandoned (their workers are stopped), and
   ``Interrupted`` is raised, within a few seconds in all.
2. A second Ctrl-C kills every worker at once and raises ``Interrupted`` immediately: no process
   is left behind, and no third is needed.
3. Workers ignore SIGINT themselves: a terminal sends Ctrl-C to the whole process group, and a
   worker that died of it could die mid-write or take the pool down with it. Only the parent
   decides. (They are born ignoring it: SIGINT is blocked while they are spawned.)

Every result yielded before ``Interrupted`` is complete, so a caller that saves each result as it
arrives (``pinsa bench``'s journal) loses only the abandoned items. In this process
(``SerialExecutor``) the first Ctrl-C abandons the running item at once: nothing else could
finish it.

A distributed engine plugs in by implementing ``Executor.imap_unordered``: Ray does, in
``pinsa.bench.ray_executor`` (``RayExecutor``; ``pinsa bench --executor ray``).
"""

from __future__ import annotations

import abc
import contextlib
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Generator, Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from types import FrameType
from typing import Any, TypeVar

A = TypeVar("A")
R = TypeVar("R")

#: How long items already running may take to finish after the first Ctrl-C.
GRACE_S = 2.0
#: How long a stopped worker gets to exit (SIGTERM: temporary files removed) before SIGKILL.
TERMINATE_S = 1.0
_POLL_S = 0.1


class Interrupted(KeyboardInterrupt):
    """Ctrl-C stopped the work; every result yielded before it is complete.

    A ``KeyboardInterrupt``, so whatever handles Ctrl-C handles this too.

    Attributes:
        abandoned: items that were running and were stopped unfinished.
        forced: a second Ctrl-C ended the work at once.
    """

    def __init__(self, abandoned: int, forced: bool) -> None:
        how = "a second Ctrl-C" if forced else "Ctrl-C"
        super().__init__(f"stopped by {how}; {abandoned} running item(s) abandoned")
        self.abandoned = abandoned
        self.forced = forced


class Executor(abc.ABC):
    """Runs a picklable function over items, yielding results as they complete."""

    @abc.abstractmethod
    def imap_unordered(self, fn: Callable[[A], R], items: Iterable[A]) -> Generator[R, None, None]:
        """Apply ``fn`` to every item; results come back in completion order.

        Closing the generator (or dropping it) stops whatever still runs.

        Raises:
            Interrupted: Ctrl-C (see the module's policy).
        """


class CtrlC:
    """Counts Ctrl-C presses while installed, instead of raising ``KeyboardInterrupt`` anywhere.

    Installed only in the main thread and only over Python's default handler: a process that
    ignores SIGINT (started in the background) or handles it itself keeps its own way.
    """

    def __init__(self) -> None:
        self.presses = 0
        self.on_press: Callable[[int], None] = lambda n: None
        self._old: Any = None
        self._installed = False

    def __enter__(self) -> CtrlC:
        if (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            self._old = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._old)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.presses += 1
        self.on_press(self.presses)


class SerialExecutor(Executor):
    """Everything in this process, in order (debugging, tiny runs)."""

    def imap_unordered(self, fn: Callable[[A], R], items: Iterable[A]) -> Generator[R, None, None]:
        """Apply ``fn`` to each item in turn.

        Raises:
            Interrupted: Ctrl-C; the running item, if any, is abandoned at once.
        """
        running = False

        def on_press(n: int) -> None:
            # inside fn nothing but an exception stops it; between items the loop below does
            if running or n >= 2:
                raise Interrupted(abandoned=int(running), forced=n >= 2)

        with CtrlC() as ctrl_c:
            ctrl_c.on_press = on_press
            for item in items:
                if ctrl_c.presses:
                    raise Interrupted(abandoned=0, forced=False)
                running = True
                try:
                    result = fn(item)
                finally:
                    running = False
                yield result


@dataclass
class _Worker:
    """One spawned worker and the pipe it is fed through."""

    process: BaseProcess
    conn: Connection
    task: int | None = None  # the index of the item it runs; None: idle


class WorkerError(Exception):
    """The traceback of an exception raised in a worker (shown as the ``__cause__``)."""

    def __str__(self) -> str:
        return str(self.args[0])


def _exit_on_sigterm(signum: int, frame: FrameType | None) -> None:
    # SystemExit unwinds the episode, so files being written atomically are removed, not left
    sys.exit(128 + signum)


def _watch_parent(parent_pid: int) -> None:
    """End this worker when its parent is gone (killed with SIGKILL: nobody will stop us)."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="pinsa-parent-watch", daemon=True).start()


def _worker_main(conn: Connection, fn: Callable[[Any], Any], parent_pid: int) -> None:
    """A worker: run ``fn`` on each ``(index, item)`` received; ``None`` or EOF ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    _watch_parent(parent_pid)
    code = 0
    try:
        _serve(conn, fn)
    except SystemExit as stop:  # terminated: the episode has unwound, its temporary files gone
        code = stop.code if isinstance(stop.code, int) else 1
    # skip the interpreter's teardown: ~1 s with a GL context and torch loaded, and nothing of
    # it matters here (every file is written and synced, every result sent)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _serve(conn: Connection, fn: Callable[[Any], Any]) -> None:
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, item = msg
        try:
            reply: tuple[int, bool, Any] = (index, True, fn(item))
        except Exception as exc:
            reply = (index, False, _portable_error(exc))
        try:
            conn.send(reply)
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            conn.send((index, False, _portable_error(exc)))
        except OSError:
            return  # the parent is gone


def _portable_error(exc: BaseException) -> tuple[BaseException | None, str]:
    """An exception as it can cross the pipe (None when it cannot), with its traceback text."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:
        return None, text
    return exc, text


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread: a child spawned now starts with it blocked (not lost here)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class ProcessExecutor(Executor):
    """A pool of ``workers`` spawned processes, one item each at a time.

    Processes are spawned, not forked: each worker creates its own headless GL context, which a
    forked copy of a parent's context would not survive. Each worker is fed through its own pipe
    (no shared queue that a dying worker could leave locked or half read), and the next item is
    sent as soon as a result arrives, before the result is handed on.
    """

    def __init__(self, workers: int, grace_s: float = GRACE_S) -> None:
        self.workers = max(1, workers)
        self.grace_s = grace_s

    def imap_unordered(self, fn: Callable[[A], R], items: Iterable[A]) -> Generator[R, None, None]:
        """Apply ``fn`` to every item in the workers; yield each result when it is done.

        Raises:
            Interrupted: Ctrl-C (the module's policy).
            BrokenProcessPool: a worker died (a crash, or killed from outside).
            Exception: whatever ``fn`` raised in a worker, with the worker's traceback as cause.
        """
        ctx = multiprocessing.get_context("spawn")
        todo = enumerate(items)
        pool: list[_Worker] = []
        closing = False

        def on_press(n: int) -> None:
            if n < 2:
                return  # the loops below see it within _POLL_S
            _kill(pool)
            if not closing:
                raise Interrupted(abandoned=sum(w.task is not None for w in pool), forced=True)

        def feed(worker: _Worker) -> None:
            nxt = None if ctrl_c.presses else next(todo, None)
            if nxt is not None:
                worker.conn.send(nxt)
                worker.task = nxt[0]

        with CtrlC() as ctrl_c:
            ctrl_c.on_press = on_press
            try:
                first = [job for _, job in zip(range(self.workers), todo, strict=False)]
                with _sigint_blocked():
                    for _ in first:
                        parent, child = ctx.Pipe()
                        process = ctx.Process(
                            target=_worker_main,
                            args=(child, fn, os.getpid()),
                            name="pinsa-worker",
                            daemon=True,
                        )
                        process.start()
                        child.close()
                        pool.append(_Worker(process, parent))
                for worker, job in zip(pool, first, strict=True):
                    worker.conn.send(job)
                    worker.task = job[0]
                deadline: float | None = None
                while any(w.task is not None for w in pool):
                    if ctrl_c.presses and deadline is None:
                        deadline = time.monotonic() + self.grace_s
                    if deadline is not None and time.monotonic() >= deadline:
                        break
                    busy = [w for w in pool if w.task is not None]
                    ready = wait([w.conn for w in busy], timeout=_POLL_S)
                    for worker in (w for w in busy if w.conn in ready):
                        result = self._receive(worker)
                        feed(worker)
                        yield result
                if ctrl_c.presses:
                    raise Interrupted(sum(w.task is not None for w in pool), forced=False)
            finally:
                closing = True
                _shut_down(pool)

    @staticmethod
    def _receive(worker: _Worker) -> Any:
        try:
            index, ok, value = worker.conn.recv()
        except (EOFError, OSError):
            worker.process.join(TERMINATE_S)
            raise BrokenProcessPool(
                f"a worker process ended while running item {worker.task} "
                f"(exit code {worker.process.exitcode})"
            ) from None
        worker.task = None
        if ok:
            return value
        exc, text = value
        if exc is None:
            raise RuntimeError(f"item {index} failed in a worker:\n{text}")
        raise exc from WorkerError(text)


def _kill(pool: list[_Worker]) -> None:
    """SIGKILL every worker now (safe inside a signal handler: no waiting)."""
    for w in pool:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            w.process.kill()


def _shut_down(pool: list[_Worker]) -> None:
    """Stop and reap every worker: no process is left behind.

    Idle workers are told to exit, busy ones terminated; any still alive after ``TERMINATE_S``
    is killed.
    """
    for w in pool:
        with contextlib.suppress(OSError, ValueError):
            if w.task is None:
                w.conn.send(None)
            else:
                w.process.terminate()
    deadline = time.monotonic() + TERMINATE_S
    for w in pool:
        w.process.join(max(0.0, deadline - time.monotonic()))
    for w in pool:
        if w.process.exitcode is None:
            _kill([w])
            w.process.join()
        w.conn.close()


def make_executor(workers: int | None) -> Executor:
    """``workers=1`` runs in-process; ``None`` uses every core."""
    n = workers if workers is not None else (os.cpu_count() or 1)
    return SerialExecutor() if n <= 1 else ProcessExecutor(n)
