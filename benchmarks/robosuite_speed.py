"""Simulation and rendering speed of the c2f_envs robosuite suite on this machine (one process, one thread).

* steps per second per task, state observations, both control modes, random actions (resets included);
* milliseconds per 84x84 frame per camera (``update_scene`` + ``render``), with the suite's render
  settings (no anti-aliasing, shadows or reflections; visual meshes coarsened on an 8 mm grid) and, for
  comparison, with the original meshes (``render_mesh_cell=0``) and with robosuite's default settings;
* the time of one ``step`` of a ``pixels+state`` env with one camera.

Usage::

    MUJOCO_GL=egl python benchmarks/robosuite_speed.py        # writes results/robosuite_speed.{json,md}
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
from c2f_envs.robosuite_env import CAMERAS, RobosuiteC2FEnv

RESULTS = Path(__file__).resolve().parent / "results"


def steps_per_second(env_id: str, control: str, steps: int) -> float:
    env = gym.make(env_id, control=control)
    env.action_space.seed(0)
    env.reset(seed=0)
    for _ in range(5):  # warm-up (robosuite's OSC compiles with numba on first use)
        env.step(env.action_space.sample())
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def ms_per_frame(task: str, camera: str, frames: int, image_size: int, variant: str) -> float:
    """``variant``: ``"suite"`` (the env's settings), ``"full_meshes"`` or ``"robosuite_default"``."""
    env = RobosuiteC2FEnv(task, obs="pixels", cameras=[camera], image_size=image_size, render_mesh_cell=0.0)
    if variant != "full_meshes":
        env._close_renderer()
        if variant == "suite":
            env.render_mesh_cell = 0.008
            env._renderer = env._make_renderer()
        else:
            # Anti-aliasing, shadows and reflections as robosuite's scene files set them.
            import mujoco

            model = env.model
            defaults = RobosuiteC2FEnv(task)
            model.vis.quality.offsamples = defaults.model.vis.quality.offsamples
            model.light_castshadow[:] = defaults.model.light_castshadow
            model.mat_reflectance[:] = defaults.model.mat_reflectance
            defaults.close()
            env._renderer = mujoco.Renderer(model, height=image_size, width=image_size)
    env.reset(seed=0)
    env._render_camera(camera)  # the first frame compiles shaders and uploads textures
    start = time.perf_counter()
    for _ in range(frames):
        env._render_camera(camera)
    ms = 1000 * (time.perf_counter() - start) / frames
    env.close()
    return ms


def ms_per_pixel_step(env_id: str, steps: int, image_size: int) -> float:
    env = gym.make(env_id, obs="pixels+state", cameras=["agentview"], image_size=image_size)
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
    parser.add_argument("--steps", type=int, default=1000, help="steps per task and control mode")
    parser.add_argument("--frames", type=int, default=100, help="frames per camera")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--render-task", default="Lift")
    args = parser.parse_args()

    command = "MUJOCO_GL=egl python benchmarks/robosuite_speed.py"
    if args.steps != 1000:
        command += f" --steps {args.steps}"
    results: dict[str, Any] = {
        "command": command,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}",
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "date": time.strftime("%Y-%m-%d"),
        "steps_per_second": {},
        "ms_per_frame": {},
    }
    for env_id in c2f_envs.list_tasks("robosuite"):
        row = {c: round(steps_per_second(env_id, c, args.steps)) for c in ("joint_delta", "ee_delta")}
        results["steps_per_second"][env_id] = row
        print(env_id, row, flush=True)
    variants = ("suite", "full_meshes", "robosuite_default")
    for camera in CAMERAS:
        row = {v: round(ms_per_frame(args.render_task, camera, args.frames, args.image_size, v), 2) for v in variants}
        results["ms_per_frame"][camera] = row
        print(camera, row, flush=True)
    results["ms_per_pixels_state_step"] = round(
        ms_per_pixel_step(f"C2F/RS-{args.render_task}-v0", args.frames, args.image_size), 2
    )

    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "robosuite_speed.json").write_text(json.dumps(results, indent=1) + "\n")
    sps = results["steps_per_second"]
    lines = [
        "# c2f_envs robosuite speed",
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
        f"## Rendering, {args.image_size}x{args.image_size}, {args.render_task}, {args.frames} frames per camera, ms",
        "",
        "| camera | suite settings | original meshes | robosuite's defaults (original meshes) |",
        "|---|---|---|---|",
        *[
            f"| {cam} | {r['suite']} | {r['full_meshes']} | {r['robosuite_default']} |"
            for cam, r in results["ms_per_frame"].items()
        ],
        "",
        f"One `step` of a `pixels+state` env with one camera (agentview): {results['ms_per_pixels_state_step']} ms.",
    ]
    (RESULTS / "robosuite_speed.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
