"""Flatten doughs through the Gymnasium environments: Greedy as a policy against a random one.

Runs Greedy (``pinsa.gym.GreedyPolicy``: the highest point, fingers along the spine) and a
uniformly random policy for a few seeds on the dough-model env, then one short Greedy episode
(a press budget of 3) on the simulated station env, and prints each return (minus the
simulated seconds the presses and scans took), N_a and the outcome. Then Greedy on four model
envs as one vector env (``gymnasium.make_vec``: the model env's batch, in two worker
processes), which reset themselves as each episode ends. Writes the last model frame
(``render()``) to ``--out``/gym_model_frame.png.

Needs the ``gym`` extra (``pip install -e ".[gym]"``).

Run: ``python examples/gym_env.py --out out/examples``
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium
import numpy as np

import pinsa.gym


def episode(env: Any, policy: Any, seed: int) -> tuple[float, dict[str, Any]]:
    """One episode; its return and last info."""
    obs, info = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        total += float(reward)
        if terminated or truncated:
            return total, info


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()

    env = gymnasium.make(pinsa.gym.MODEL_ENV_ID, render_mode="rgb_array")
    greedy = pinsa.gym.GreedyPolicy(env.unwrapped.mapping)
    env.action_space.seed(0)

    def random_policy(obs: Any, info: dict[str, Any]) -> np.ndarray:
        return env.action_space.sample()

    print(f"{pinsa.gym.MODEL_ENV_ID}:")
    print(f"  {'policy':8} {'seed':>4} {'return [s]':>11} {'N_a':>4} {'H [mm]':>7}  outcome")
    for name, policy in (("greedy", greedy), ("random", random_policy)):
        for seed in range(args.seeds):
            ret, info = episode(env, policy, seed)
            print(
                f"  {name:8} {seed:4d} {ret:11.1f} {info['presses']:4d} "
                f"{info['height_m'] * 1000:7.1f}  {info['outcome']}"
            )
    # a stall is charged the rest of the press budget: it returns less than any flat episode
    print("  (random stalls before the dough is flat: charged the rest of the budget, -(N+1) C)")
    args.out.mkdir(parents=True, exist_ok=True)
    frame = env.render()
    env.close()
    frame_path = args.out / "gym_model_frame.png"
    from pinsa.plotting import pyplot

    pyplot().imsave(frame_path, frame[::-1])  # row 0 is the board's -y: flip for y up

    station = gymnasium.make(pinsa.gym.STATION_ENV_ID, max_presses=3)
    ret, info = episode(station, pinsa.gym.GreedyPolicy(station.unwrapped.mapping), 0)
    station.close()
    print(f"{pinsa.gym.STATION_ENV_ID} (press budget 3):")
    print(
        f"  greedy      0 {ret:11.1f} {info['presses']:4d} {info['height_m'] * 1000:7.1f}  "
        f"{info['outcome']} (T = {info['time_s']:.1f} s, calibration and first scan included)"
    )

    # four model envs in two worker processes; an env whose episode ended resets on its next step
    envs = gymnasium.make_vec(pinsa.gym.MODEL_ENV_ID, num_envs=4, workers=2)
    policy = pinsa.gym.GreedyPolicy(envs.get_attr("mapping")[0])
    obs, info = envs.reset(seed=0)
    returns, ended = np.zeros(4), []
    for _ in range(60):
        obs, reward, terminated, truncated, info = envs.step(policy(obs, info))
        returns += reward
        for i in np.flatnonzero(terminated | truncated):
            ended.append(
                f"env {i}: {returns[i]:.1f} s, {info['presses'][i]} presses, {info['outcome'][i]}"
            )
            returns[i] = 0.0
    envs.close()
    print(f"{pinsa.gym.MODEL_ENV_ID} x 4 (make_vec, 2 workers), 60 steps, Greedy:")
    for line in ended:
        print(f"  {line}")
    print(f"wrote {frame_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
