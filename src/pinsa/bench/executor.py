"""Where episodes run: in this process or in a pool of processes.

A distributed engine (e.g. Ray) plugs in by implementing ``Executor.imap_unordered``.
"""

from __future__ import annotations

import abc
import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import TypeVar

A = TypeVar("A")
R = TypeVar("R")


class Executor(abc.ABC):
    """Runs a picklable function over items, yielding results as they complete."""

    @abc.abstractmethod
    def imap_unordered(self, fn: Callable[[A], R], items: Iterable[A]) -> Iterator[R]:
        """Apply ``fn`` to every item; results come back in completion order."""


class SerialExecutor(Executor):
    """Everything in this process, in order (debugging, tiny runs)."""

    def imap_unordered(self, fn: Callable[[A], R], items: Iterable[A]) -> Iterator[R]:
        """Apply ``fn`` to each item in turn."""
        for item in items:
            yield fn(item)


class ProcessExecutor(Executor):
    """A pool of ``workers`` spawned processes.

    Processes are spawned, not forked: each worker creates its own headless GL context, which a
    forked copy of a parent's context would not survive.
    """

    def __init__(self, workers: int) -> None:
        self.workers = max(1, workers)

    def imap_unordered(self, fn: Callable[[A], R], items: Iterable[A]) -> Iterator[R]:
        """Keep at most ``2 * workers`` tasks in flight; yield each result when it is done."""
        ctx = multiprocessing.get_context("spawn")
        pending: set[Future[R]] = set()
        it = iter(items)
        with ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx) as pool:
            for item in it:
                pending.add(pool.submit(fn, item))
                if len(pending) >= 2 * self.workers:
                    break
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
                    nxt = next(it, None)
                    if nxt is not None:
                        pending.add(pool.submit(fn, nxt))


def make_executor(workers: int | None) -> Executor:
    """``workers=1`` runs in-process; ``None`` uses every core."""
    n = workers if workers is not None else (os.cpu_count() or 1)
    return SerialExecutor() if n <= 1 else ProcessExecutor(n)
