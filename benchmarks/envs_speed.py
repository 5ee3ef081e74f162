"""Simulation and rendering speed of a c2f_envs suite (Meta-World or robosuite) on this machine.

One process, one thread:

* steps per second per task, state observations, both control modes, random actions (resets included;
  robosuite: after 5 warm-up steps, as its OSC controller compiles with numba on first use);
* milliseconds per 84x84 frame per camera (``update_scene`` + ``render``; Meta-World: plus the upright
  flip). robosuite: with the suite's render settings (no anti-aliasing, shadows or reflections; visual
  meshes coarsened on an 8 mm grid) and, for comparison, with the original meshes
  (``render_mesh_cell=0``) and with robosuite's default settings;
* the time of one ``step`` of a ``pixels+state`` env with one camera.

Usage::

    MUJOCO_GL=egl python benchmarks/envs_speed.py                    # writes results/envs_speed.{json,md}
    MUJOCO_GL=egl python benchmarks/envs_speed.py --suite robosuite  # writes results/robosuite_speed.{json,md}

Until commit 3615d16 the robosuite run was ``benchmarks/robosuite_speed.py``, the same measurement.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
from _shared import RESULTS, machine

import c2f_envs

#: Per suite: result file, default steps, frames and render task, warm-up steps, pixel-step camera.
SUITES: dict[str, dict[str, Any]] = {
    "metaworld": {"name": "envs_speed", "steps": 2000, "frames": 200, "render_task": "C2F/MW-pick-place-v3",
                  "warmup": 0, "camera": "corner", "title": "c2f_envs speed"},
    "robosuite": {"name": "robosuite_speed", "steps": 1000, "frames": 100, "render_task": "Lift",
                  "warmup": 5, "camera": "agentview", "title": "c2f_envs robosuite speed"},
}  # fmt: skip
RS_VARIANTS = ("suite", "full_meshes", "robosuite_default")


def ms_per_step(env: gym.Env, steps: int, warmup: int = 0) -> float:
    """Milliseconds per random-action ``step`` of ``env`` from a reset at seed 0, resets included (after
    ``warmup`` untimed steps and a new reset at seed 0)."""
    env.action_space.seed(0)
    env.reset(seed=0)
    if warmup:
        for _ in range(warmup):
            env.step(env.action_space.sample())
        env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    ms = 1000 * (time.perf_counter() - start) / steps
    env.close()
    return ms


def ms_per_render(render: Any, frames: int) -> float:
    render()  # the first frame compiles shaders and uploads textures
    start = time.perf_counter()
    for _ in range(frames):
        render()
    return 1000 * (time.perf_counter() - start) / frames


def mw_ms_per_frame(env_id: str, camera: str, frames: int, image_size: int) -> float:
    env = gym.make(env_id, obs="pixels", cameras=[camera], image_size=image_size)
    env.reset(seed=0)
    ms = ms_per_render(lambda: env.unwrapped._render_camera(camera), frames)
    env.close()
    return ms


def rs_ms_per_frame(task: str, camera: str, frames: int, image_size: int, variant: str) -> float:
    """``variant``: ``"suite"`` (the env's settings), ``"full_meshes"`` or ``"robosuite_default"``."""
    from c2f_envs.robosuite_env import RobosuiteC2FEnv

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
    ms = ms_per_render(lambda: env._render_camera(camera), frames)
    env.close()
    return ms


def render_lines(suite: str, results: dict[str, Any], args: argparse.Namespace) -> list[str]:
    title = f"## Rendering, {args.image_size}x{args.image_size}, {args.render_task}, {args.frames} frames per camera"
    frames = results["ms_per_frame"]
    if suite == "metaworld":
        table = ["| camera | ms per frame |", "|---|---|", *[f"| {cam} | {ms} |" for cam, ms in frames.items()]]
        step = f"One `step` of a `pixels+state` env with one camera: {results['ms_per_pixels_state_step']} ms."
    else:
        title += ", ms"
        table = [
            "| camera | suite settings | original meshes | robosuite's defaults (original meshes) |",
            "|---|---|---|---|",
            *[f"| {cam} | {r['suite']} | {r['full_meshes']} | {r['robosuite_default']} |" for cam, r in frames.items()],
        ]
        step = (
            f"One `step` of a `pixels+state` env with one camera (agentview): {results['ms_per_pixels_state_step']} ms."
        )
    return [title, "", *table, "", step]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", choices=sorted(SUITES), default="metaworld")
    parser.add_argument(
        "--steps", type=int, default=None, help="steps per task and control mode (2000; robosuite 1000)"
    )
    parser.add_argument("--frames", type=int, default=None, help="frames per camera (200; robosuite 100)")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--render-task", default=None, help="C2F/MW-pick-place-v3; robosuite: Lift")
    args = parser.parse_args()
    conf = SUITES[args.suite]
    args.steps = args.steps or conf["steps"]
    args.frames = args.frames or conf["frames"]
    args.render_task = args.render_task or conf["render_task"]

    command = "MUJOCO_GL=egl python benchmarks/envs_speed.py" + (f" --suite {args.suite}" * (args.suite != "metaworld"))
    if args.steps != conf["steps"]:
        command += f" --steps {args.steps}"
    results: dict[str, Any] = {
        "command": command,
        "machine": machine(),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "date": time.strftime("%Y-%m-%d"),
        "steps_per_second": {},
        "ms_per_frame": {},
    }
    for env_id in c2f_envs.list_tasks(args.suite):
        row = {
            c: round(1000 / ms_per_step(gym.make(env_id, control=c), args.steps, conf["warmup"]))
            for c in ("joint_delta", "ee_delta")
        }
        results["steps_per_second"][env_id] = row
        print(env_id, row, flush=True)
    if args.suite == "metaworld":
        from c2f_envs.metaworld_env import CAMERAS

        for camera in CAMERAS:
            results["ms_per_frame"][camera] = round(
                mw_ms_per_frame(args.render_task, camera, args.frames, args.image_size), 2
            )
            print(camera, results["ms_per_frame"][camera], flush=True)
        pixel_env = args.render_task
    else:
        from c2f_envs.robosuite_env import CAMERAS as RS_CAMERAS

        for camera in RS_CAMERAS:
            results["ms_per_frame"][camera] = {
                v: round(rs_ms_per_frame(args.render_task, camera, args.frames, args.image_size, v), 2)
                for v in RS_VARIANTS
            }
            print(camera, results["ms_per_frame"][camera], flush=True)
        pixel_env = f"C2F/RS-{args.render_task}-v0"
    env = gym.make(pixel_env, obs="pixels+state", cameras=[conf["camera"]], image_size=args.image_size)
    results["ms_per_pixels_state_step"] = round(ms_per_step(env, args.frames), 2)

    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{conf['name']}.json").write_text(json.dumps(results, indent=1) + "\n")
    sps = results["steps_per_second"]
    lines = [
        f"# {conf['title']}",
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
        *render_lines(args.suite, results, args),
    ]
    (RESULTS / f"{conf['name']}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
