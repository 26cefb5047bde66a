"""Steps per second of the Gymnasium environments, a model step's parts, and the vector forms.

The single envs (``pinsa.gym``) on one core; where a model env step's time goes; the model env
vectorised (Gymnasium's ``sync`` and ``async``, pinsa's batch with 0, 1 or 2 workers) on one core
and on two.

Run: ``python benchmarks/bench_gym.py`` (or ``make bench``; needs the ``gym`` extra).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import one_core, station_with

# isort: split
import os
import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

#: The targets of issue 24 (steps a second): the model env on one core, a vector env on two.
TARGET_SINGLE = 10_000
TARGET_VECTOR = 50_000
#: Env-steps per vector measurement (autoresets included).
VECTOR_STEPS = 480


def _episodes(
    env: Any, policy: Callable[[Any, dict[str, Any]], Any], seeds: range, max_steps: int
) -> tuple[int, float, float]:
    """(steps, seconds in step, seconds in reset) over one episode per seed."""
    steps, step_s, reset_s = 0, 0.0, 0.0
    for seed in seeds:
        t0 = time.perf_counter()
        obs, info = env.reset(seed=seed)
        reset_s += time.perf_counter() - t0
        for _ in range(max_steps):
            t0 = time.perf_counter()
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            step_s += time.perf_counter() - t0
            steps += 1
            if terminated or truncated:
                break
    return steps, step_s, reset_s


def _row(name: str, runs: list[tuple[int, float, float]], episodes: int) -> str:
    steps = statistics.median(r[0] for r in runs)
    per_step = statistics.median(r[0] / r[1] for r in runs)
    overall = statistics.median(r[0] / (r[1] + r[2]) for r in runs)
    reset_ms = statistics.median(1000 * r[2] / episodes for r in runs)
    return f"| {name} | {steps:.0f} | {per_step:,.1f} | {overall:,.1f} | {reset_ms:,.0f} |"


@contextmanager
def _timed(spent: dict[str, float], parts: dict[str, tuple[Any, str]]) -> Iterator[None]:
    """Time the named methods (``name: (class, method)``) into ``spent`` meanwhile."""
    saved = []
    for name, (owner, method) in parts.items():
        original = getattr(owner, method)
        saved.append((owner, method, vars(owner).get(method)))

        def timed(*args: Any, _f: Any = original, _name: str = name, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return _f(*args, **kwargs)
            finally:
                spent[_name] += time.perf_counter() - t0

        setattr(owner, method, timed)
    try:
        yield
    finally:
        for owner, method, own in reversed(saved):
            if own is None:  # inherited: uncover the base class's again
                delattr(owner, method)
            else:
                setattr(owner, method, own)


def _split(repeats: int) -> tuple[list[str], float, float]:
    """Where a model step's time goes (us a step, median of ``repeats``): rows, step, press."""
    import pinsa.gym as pg
    import pinsa.loop
    import pinsa.perception.field
    import pinsa.sim.model
    from pinsa.dough import Dough

    parts = {
        "step": (pg.DoughFlattenModelEnv, "step"),
        "engine": (pinsa.loop.Flattening, "press"),
        "press": (Dough, "press"),
        "capture": (pinsa.sim.model.FieldCamera, "_capture"),
        "measure": (pinsa.perception.field.FieldPerception, "measure"),
        "observe": (pg.DoughFlattenModelEnv, "_observe"),
    }
    env = pg.DoughFlattenModelEnv()
    policy = pg.GreedyPolicy(env.mapping)
    _episodes(env, policy, range(1), 1000)  # compiled kernels loaded before the clock starts
    runs = []
    for _ in range(repeats):
        spent = dict.fromkeys(parts, 0.0)
        with _timed(spent, parts):
            steps, _, _ = _episodes(env, policy, range(10), 1000)
        runs.append({k: 1e6 * v / steps for k, v in spent.items()})
    us = {k: statistics.median(r[k] for r in runs) for k in parts}
    # the observation is binned after the engine's step; the scan is inside it
    engine_rest = us["engine"] - us["press"] - us["capture"] - us["measure"]
    env_rest = us["step"] - us["engine"] - us["observe"]
    rows = [
        ("`Dough.press` (the dough model)", us["press"]),
        ("the scan's capture (`field_cloud`: the true field as a cloud)", us["capture"]),
        ("the scan's `measure()` (H, highest point, spine)", us["measure"]),
        ("the engine's rest (envelope, Home, end rules, records)", engine_rest),
        ("the observation (64 x 64 height map of the cloud)", us["observe"]),
        ("the env's rest (action, reward, info)", env_rest),
    ]
    table = [f"| {name} | {t:,.0f} | {100 * t / us['step']:.0f} % |" for name, t in rows] + [
        f"| **a step** | **{us['step']:,.0f}** | 100 % |"
    ]
    return table, us["step"], us["press"]


def _cpu_s(processes: list[Any]) -> float:
    """CPU seconds (user and system) the processes have used so far (Linux; 0 elsewhere)."""
    ticks = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    total = 0.0
    for process in processes:
        try:
            with open(f"/proc/{process.pid}/stat") as stat:
                fields = stat.read().rpartition(")")[2].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / ticks  # utime, stime
    return total


def _vector_run(envs: Any, env_steps: int) -> tuple[float, float, float]:
    """Greedy on a vector env: env-steps a second; CPU us an env-step, all processes, the caller."""
    import pinsa.gym as pg

    inner = envs.unwrapped
    workers = list(getattr(inner, "processes", None) or getattr(inner, "_processes", []))
    policy = pg.GreedyPolicy(envs.get_attr("mapping")[0])
    obs, info = envs.reset(seed=0)
    for _ in range(3):
        obs, _, _, _, info = envs.step(policy(obs, info))
    steps = max(1, env_steps // envs.num_envs)
    t0, c0, w0 = time.perf_counter(), time.process_time(), _cpu_s(workers)
    for _ in range(steps):
        obs, _, _, _, info = envs.step(policy(obs, info))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = steps * envs.num_envs
    return n / wall, 1e6 * (cpu + _cpu_s(workers) - w0) / n, 1e6 * cpu / n


def _vectors(repeats: int) -> list[str]:
    """The vector table's rows: each form's env-steps a second and CPU, on one core or two.

    The forms take turns within each repeat, so that a shared machine's load falls on all alike.
    """
    import gymnasium

    import pinsa.gym as pg

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    forms: list[tuple[str, str, int, dict[str, Any], bool]] = [
        # (name, vectorization_mode, num_envs, make_vec arguments, pinned to one core)
        ("Gymnasium `sync`", "sync", 4, {}, True),
        ("pinsa batch, in process", "vector_entry_point", 4, {}, True),
        ("pinsa batch, 1 worker", "vector_entry_point", 4, {"workers": 1}, False),
        ("Gymnasium `async` (a process an env)", "async", 2, {}, False),
        ("pinsa batch, 2 workers", "vector_entry_point", 2, {"workers": 2}, False),
        ("Gymnasium `async` (a process an env)", "async", 8, {}, False),
        ("pinsa batch, 2 workers", "vector_entry_point", 8, {"workers": 2}, False),
    ]
    runs: list[list[tuple[float, float, float]]] = [[] for _ in forms]
    for _ in range(repeats):
        for (_, mode, num_envs, kwargs, pinned), form_runs in zip(forms, runs, strict=True):
            with one_core() if pinned else _unpinned():
                envs = gymnasium.make_vec(
                    pg.MODEL_ENV_ID, num_envs=num_envs, vectorization_mode=mode, **kwargs
                )
                try:
                    form_runs.append(_vector_run(envs, VECTOR_STEPS))
                finally:
                    envs.close()
    rows = []
    for (name, mode, num_envs, kwargs, pinned), form_runs in zip(forms, runs, strict=True):
        rate, cpu, main = (statistics.median(r[k] for r in form_runs) for k in range(3))
        workers = kwargs.get("workers", num_envs if mode == "async" else 0)
        per_worker = num_envs // workers if workers else num_envs
        usable = 1 if pinned else min(cores or 1, max(workers, 1))
        rows.append(
            f"| {name} | {workers} | {per_worker} | {usable} | {rate:,.0f} | {cpu:,.0f} | "
            f"{main:,.0f} | {usable * 1e6 / cpu:,.0f} |"
        )
    return rows


@contextmanager
def _unpinned() -> Iterator[None]:
    yield


def run(repeats: int = 3) -> str:
    try:
        import gymnasium
    except ImportError:
        return (
            "## Gymnasium environments (`bench_gym`)\n\n"
            "Skipped: gymnasium is not installed (`pip install -e '.[gym]'`).\n"
        )
    import pinsa.gym as pg

    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows = []
    with one_core() as pinned:
        model = gymnasium.make(pg.MODEL_ENV_ID)
        greedy = pg.GreedyPolicy(model.unwrapped.mapping)
        model.action_space.seed(0)

        def sample(obs: Any, info: dict[str, Any]) -> Any:
            return model.action_space.sample()

        cpu_us = []
        for name, policy in (("greedy", greedy), ("random", sample)):
            runs = []
            for _ in range(repeats):
                c0 = time.process_time()
                runs.append(_episodes(model, policy, range(10), 1000))
                cpu_us.append(1e6 * (time.process_time() - c0) / runs[-1][0])
            rows.append(_row(f"`{pg.MODEL_ENV_ID}`, {name}, 10 episodes", runs, 10))
        model.close()
        # the vector envs' figures count their autoresets: compare with Greedy's, resets in
        greedy_cpu_us = statistics.median(cpu_us[:repeats])
        split, step_us, press_us = _split(repeats)
        for renderer in ("mujoco", "fast"):
            cfg = station_with(camera={"renderer": renderer})
            station = gymnasium.make(pg.STATION_ENV_ID, config=cfg)
            policy = pg.GreedyPolicy(station.unwrapped.mapping)
            runs = [_episodes(station, policy, range(1), 5) for _ in range(repeats)]
            station.close()
            rows.append(_row(f"`{pg.STATION_ENV_ID}`, greedy, renderer `{renderer}`", runs, 1))
    vectors = _vectors(repeats)
    load_after = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rest_us = step_us - press_us
    lines = [
        "## Gymnasium environments (`bench_gym`)",
        "",
        f"One process, {pinned}, median of {repeats} runs. *step/s*: steps over the time in "
        "`step`; *with resets*: over `step` and `reset` together. A model step is one "
        "`Dough.press`, a scan of the true field (its cloud and `measure()`) and the 64 x 64 "
        "height map; a station step is the loop's press, Home and scan (render, segmentation, "
        "measure); a station reset builds the MuJoCo scene, connects, calibrates and scans (5 "
        "steps a run).",
        "",
        "| env, policy | steps a run | step/s | with resets | ms per reset |",
        "|---|---|---|---|---|",
        *rows,
        "",
        "### Where a model step's time goes",
        "",
        "Greedy, 10 episodes, one core; each part timed around its call (us a step, median of "
        f"{repeats} runs; the timers add about a microsecond each).",
        "",
        "| part | us a step | share |",
        "|---|---|---|",
        *split,
        "",
        f"The target of {TARGET_SINGLE:,} steps/s is {1e6 / TARGET_SINGLE:.0f} us a step. "
        f"Without the press a step takes {rest_us:,.0f} us here, so even a free press gives "
        f"{1e6 / rest_us:,.0f} steps/s; with the press at 50 us, "
        f"{1e6 / (rest_us + 50):,.0f}.",
        "",
        "### The model env as a vector env",
        "",
        f"Greedy, {VECTOR_STEPS} env-steps a run after 3 untimed ones, autoresets included, "
        f"median of {repeats} runs, the forms taking turns. *cores*: what the form can use "
        "(the process pinned to one, or its workers on the machine's). *CPU*: the CPU time an "
        "env-step of all its processes, *main* of the calling one (the policy, the requests "
        "and answers, the batching; the steps too without workers). *CPU allows*: cores x "
        "1e6 / CPU, the rate on idle cores that never wait for one another (on a shared "
        "machine the wall-clock rate is lower). The single env, Greedy with its resets, takes "
        f"{greedy_cpu_us:,.0f} us of CPU a step: {1e6 / greedy_cpu_us:,.0f} steps/s a core.",
        "",
        "| form | workers | envs a worker | cores | env-steps/s | CPU us | main us | CPU allows |",
        "|---|---|---|---|---|---|---|---|",
        *vectors,
        "",
        f"The target of {TARGET_VECTOR:,} env-steps/s on 2 cores is "
        f"{2e6 / TARGET_VECTOR:.0f} us of CPU an env-step, everything included: less than the "
        "press alone takes today, and less than the press's 50 us goal.",
        "",
        f"Load average (1 min) {load_before:.1f} before, {load_after:.1f} after: the machine is "
        "shared.",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
