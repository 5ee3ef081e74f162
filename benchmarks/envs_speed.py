"""Simulation and rendering speed of the c2f_envs suite on this machine (one process, one thread).

* steps per second per task, state observations, both control modes, random actions (resets included);
* milliseconds per 84x84 frame per camera (``update_scene`` + ``render`` + the upright flip), and the
  time of one ``step`` of a ``pixels+state`` env with one camera.

Usage::

    MUJOCO_GL=egl python benchmarks/envs_speed.py        # writes results/envs_speed.{json,md}
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np

import c2f_envs
from c2f_envs.metaworld_env import CAMERAS

RESULTS = Path(__file__).resolve().parent / "results"


def steps_per_second(env_id: str, control: str, steps: int) -> float:
    env = gym.make(env_id, control=control)
    env.action_space.seed(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def ms_per_frame(env_id: str, camera: str, frames: int, image_size: int) -> float:
    env = gym.make(env_id, obs="pixels", cameras=[camera], image_size=image_size)
    env.reset(seed=0)
    base = env.unwrapped
    base._render_camera(camera)  # the first frame compiles shaders and uploads textures
    start = time.perf_counter()
    for _ in range(frames):
        base._render_camera(camera)
    ms = 1000 * (time.perf_counter() - start) / frames
    env.close()
    return ms


def ms_per_pixel_step(env_id: str, steps: int, image_size: int) -> float:
    env = gym.make(env_id, obs="pixels+state", cameras=["corner"], image_size=image_size)
    env.action_space.seed(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    ms = 1000 * (time.perf_counter() - start) / steps
    env.close()
    return ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2000, help="steps per task and control mode")
    parser.add_argument("--frames", type=int, default=200, help="frames per camera")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--render-task", default="C2F/MW-pick-place-v3")
    args = parser.parse_args()

    results: dict[str, Any] = {
        "command": "MUJOCO_GL=egl python benchmarks/envs_speed.py",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}",
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "date": time.strftime("%Y-%m-%d"),
        "steps_per_second": {},
        "ms_per_frame": {},
    }
    for env_id in c2f_envs.list_tasks("metaworld"):
        row = {c: round(steps_per_second(env_id, c, args.steps)) for c in ("joint_delta", "ee_delta")}
        results["steps_per_second"][env_id] = row
        print(env_id, row, flush=True)
    for camera in CAMERAS:
        ms = ms_per_frame(args.render_task, camera, args.frames, args.image_size)
        results["ms_per_frame"][camera] = round(ms, 2)
        print(camera, f"{ms:.2f} ms/frame", flush=True)
    results["ms_per_pixels_state_step"] = round(ms_per_pixel_step(args.render_task, args.frames, args.image_size), 2)

    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "envs_speed.json").write_text(json.dumps(results, indent=1) + "\n")
    sps = results["steps_per_second"]
    lines = [
        "# c2f_envs speed",
        "",
        f"Command: `{results['command']}`; {results['machine']}; MUJOCO_GL={results['mujoco_gl']}; {results['date']}.",
        "",
        f"## Steps per second (state observations, random actions, {args.steps} steps, resets included)",
        "",
        "| task | joint_delta | ee_delta |",
        "|---|---|---|",
        *[f"| {env_id} | {row['joint_delta']} | {row['ee_delta']} |" for env_id, row in sps.items()],
        "",
        f"Median: joint_delta {np.median([r['joint_delta'] for r in sps.values()]):.0f} steps/s, "
        f"ee_delta {np.median([r['ee_delta'] for r in sps.values()]):.0f} steps/s.",
        "",
        f"## Rendering, {args.image_size}x{args.image_size}, {args.render_task}, {args.frames} frames per camera",
        "",
        "| camera | ms per frame |",
        "|---|---|",
        *[f"| {cam} | {ms} |" for cam, ms in results["ms_per_frame"].items()],
        "",
        f"One `step` of a `pixels+state` env with one camera: {results['ms_per_pixels_state_step']} ms.",
    ]
    (RESULTS / "envs_speed.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
