"""Items as Ray tasks: ``pinsa bench --executor ray [--address ADDR]`` (``pinsa[distributed]``).

The same seam as the local pool (``pinsa.bench.executor``): ``imap_unordered(fn, items)`` yields
results as tasks finish, so ``run_bench`` journals each row as it arrives and ``--resume`` works as
with the local executor; the rows are the same, seed for seed (each depends on its spec only).

Where it runs (``address``, Ray's own meaning, passed to ``ray.init``):

- None: a Ray instance in this process's session: the one already initialised (a test's
  ``ray.init(num_cpus=2)``), or the cluster ``RAY_ADDRESS`` names, or else a new local one with
  ``workers`` CPUs (every core by default), shut down afterwards;
- ``"auto"``: the cluster already running on this machine (``ray start --head``);
- ``"ray://HEAD:10001"``: a remote cluster through the Ray Client.

Every node must import ``pinsa`` and its dependencies (the same environment on every node, or a
``runtime_env`` with ``py_modules``/``pip``); the tasks set ``MUJOCO_GL=egl`` where it is unset.
Files an item writes itself (``pinsa bench``'s first-seed figures, ``--rerun`` recordings) land
on the node that ran it: on a multi-node cluster give ``--out``/``--rerun`` a shared filesystem.

Ctrl-C follows the module policy of ``pinsa.bench.executor``: the first stops submitting, lets the
running tasks finish for ``grace_s`` and cancels the rest; a second cancels every task at once.
Tasks ignore SIGINT themselves and are cancelled with ``force=True`` (their worker is killed).
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Callable, Generator, Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from pinsa.bench.executor import GRACE_S, CtrlC, Executor, Interrupted, WorkerError
from pinsa.errors import InputError

A = TypeVar("A")
R = TypeVar("R")

_POLL_S = 0.1
NO_RAY = "--executor ray needs Ray: pip install 'pinsa[distributed]' (ray)"


def import_ray() -> Any:
    """The ``ray`` module, or an ``InputError`` saying how to install it.

    Raises:
        InputError: Ray is not installed.
    """
    try:
        import ray
    except ImportError:
        raise InputError(NO_RAY) from None
    return ray


def _run_item(fn: Callable[[Any], Any], item: Any) -> Any:
    """One item in a Ray worker: headless GL and SIGINT ignored (only the driver decides)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    # ValueError: not the worker's main thread, where it cannot be ignored from
    with contextlib.suppress(ValueError):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return fn(item)


class RayExecutor(Executor):
    """Each item a Ray task (one CPU each), at most ``max_in_flight`` submitted at a time.

    Args:
        address: the cluster (module docstring); None: the current or a new local instance.
        max_in_flight: tasks submitted at once (``--workers``); None: the cluster's CPUs. A
            new local instance gets this many CPUs.
        runtime_env: Ray's ``runtime_env`` for the tasks when this executor connects (e.g.
            ``{"py_modules": ["src/pinsa"]}`` for a cluster whose nodes lack the code).
        grace_s: how long running tasks may finish after the first Ctrl-C.
    """

    def __init__(
        self,
        address: str | None = None,
        *,
        max_in_flight: int | None = None,
        runtime_env: dict[str, Any] | None = None,
        grace_s: float = GRACE_S,
    ) -> None:
        self.address = address
        self.max_in_flight = max_in_flight
        self.runtime_env = runtime_env
        self.grace_s = grace_s

    def _connect(self, ray: Any) -> bool:
        """Initialise Ray unless it is; True when this call did (and so shuts it down)."""
        if ray.is_initialized():
            return False
        local = self.address is None and not os.environ.get("RAY_ADDRESS")
        kwargs: dict[str, Any] = {
            "address": self.address,
            "runtime_env": self.runtime_env,
            "logging_level": "warning",
        }
        if local:
            kwargs |= {"num_cpus": self.max_in_flight, "include_dashboard": False}
        try:
            ray.init(**kwargs)
        except ConnectionError as exc:
            raise InputError(f"--address {self.address}: no Ray cluster there ({exc})") from None
        return True

    def imap_unordered(self, fn: Callable[[A], R], items: Iterable[A]) -> Generator[R, None, None]:
        """Apply ``fn`` to every item as Ray tasks; yield each result when it is done.

        Raises:
            Interrupted: Ctrl-C (the policy of ``pinsa.bench.executor``).
            InputError: Ray is not installed, or no cluster at ``address``.
            BrokenProcessPool: a worker died (a crash, or killed from outside).
            Exception: whatever ``fn`` raised in a task, with the task's traceback as cause.
        """
        ray = import_ray()
        started = self._connect(ray)
        pending: dict[Any, int] = {}
        closing = False
        try:
            task = ray.remote(num_cpus=1, max_retries=0)(_run_item)
            limit = self.max_in_flight or max(1, int(ray.cluster_resources().get("CPU", 1)))
            fn_ref = ray.put(fn)
            todo: Iterator[tuple[int, A]] = enumerate(items)

            def on_press(n: int) -> None:
                if n < 2:
                    return  # the loop below sees it within _POLL_S
                _cancel(ray, pending)
                if not closing:
                    raise Interrupted(abandoned=len(pending), forced=True)

            def fill() -> None:
                while len(pending) < limit and not ctrl_c.presses:
                    nxt = next(todo, None)
                    if nxt is None:
                        return
                    pending[task.remote(fn_ref, nxt[1])] = nxt[0]

            with CtrlC() as ctrl_c:
                ctrl_c.on_press = on_press
                fill()
                deadline: float | None = None
                while pending:
                    if ctrl_c.presses and deadline is None:
                        deadline = time.monotonic() + self.grace_s
                    if deadline is not None and time.monotonic() >= deadline:
                        break
                    ready, _ = ray.wait(list(pending), num_returns=1, timeout=_POLL_S)
                    for ref in ready:
                        index = pending.pop(ref)
                        result = _result(ray, ref, index)
                        fill()
                        yield result
                if ctrl_c.presses:
                    raise Interrupted(abandoned=len(pending), forced=False)
        except KeyboardInterrupt as exc:
            if isinstance(exc, Interrupted):
                raise
            # Ray turns the Interrupted raised by a second Ctrl-C in a wait into a plain one
            raise Interrupted(abandoned=len(pending), forced=True) from None
        finally:
            closing = True
            _cancel(ray, pending)
            if started:
                ray.shutdown()


def _result(ray: Any, ref: Any, index: int) -> Any:
    """A finished task's value; its exception re-raised as itself, the task's traceback as cause."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, Exception):
            raise cause from WorkerError(str(exc))
        raise RuntimeError(f"item {index} failed in a Ray task:\n{exc}") from None
    except ray.exceptions.WorkerCrashedError as exc:
        raise BrokenProcessPool(f"the Ray worker running item {index} died ({exc})") from None


def _cancel(ray: Any, pending: dict[Any, int]) -> None:
    """Cancel every pending task, killing its worker (nothing is left running)."""
    for ref in list(pending):
        try:
            ray.cancel(ref, force=True)
        except Exception:  # already finished, or the cluster is gone: nothing left to stop
            continue
