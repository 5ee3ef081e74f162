"""Training cost of CQN and ARSQ on this machine: updates, acting, throughput, where the time goes.

Every figure is measured in one process, variants interleaved round by round, so that other load on
the machine affects all alike (the load average is recorded). On CUDA every timed block is closed by
``torch.cuda.synchronize()``, so a time covers the kernels it launched, not only their launch.

Sections (``--sections``):

- ``limits``: GFLOP/s of a plain large matmul (fp32, and bf16 where it is measured, see ``--bf16``) and
  of the camera encoder's convolution shapes alone: what this device can do, so every other figure
  says how far it is.
- ``update``: ms per gradient update (``model.train(1, batch_size)``: sampling, losses, backward,
  optimizer and target update) in fp32 and with ``mixed_precision=True`` (bf16 autocast):
  ``pixel_cqn``: CQN, one 84x84 RGB camera plus the 8-d proprioception (``MultiInputPolicy``, the
  paper network: encoder 32/64/128/256, dueling streams of 2 x 512), 256 online + 256 demo rows;
  ``state``: CQN (also with ``shared_dueling_body=True``) and ARSQ at Meta-World shapes (47-d
  observation, 8-d action, 3 levels x 5 bins), 512 x 512, 256 + 256 rows, against SB3's SAC (512 x 512,
  batch 512). With the matmul/conv FLOPs of
  one update (``torch.utils.flop_counter``) and the achieved GFLOP/s.
- ``act``: ms per ``predict`` of one observation (stochastic, as when collecting data, and
  deterministic), CQN and ARSQ, state and pixels; with the ratio ARSQ / CQN (ARSQ paper, Table 3).
- ``throughput``: env steps per second of ``learn()`` on ``C2F/MW-pick-place-v3`` (state; acting,
  env stepping and one update per step included) for CQN, ARSQ and SAC, with the head-to-head
  benchmark's configs (``zoo_configs``) and 10 scripted demos.
- ``floor`` (computed when ``limits`` and ``update`` both ran): the lowest time each update could take
  here, its FLOPs at the device's limit (a plain large matmul's rate; pixels: the encoder
  convolutions' rate), and what the state ratios to SAC would be at that floor.
- ``profile``: ``torch.profiler`` table of a pixel and a state CQN update, operator self time by
  kind (matmuls, convolutions, normalisations, other ATen ops) and the rest of the wall time
  (Python, autograd engine, dispatch).

Usage::

    python benchmarks/cost.py                      # CPU: benchmarks/results/cost_cpu.{json,md}
    python benchmarks/cost.py --device cuda        # GPU: benchmarks/results/cost_cuda.{json,md}
    python benchmarks/cost.py --quick --out /tmp   # tiny shapes, seconds (what the tests run)

bf16 is measured only where it is native (``--bf16 auto``, the default: a CUDA GPU with bf16, a CPU
with AMX or AVX-512 BF16; :mod:`sb3_c2f.common.precision`): emulated bf16 is many times slower than
fp32, and its limits and floors would describe nothing anyone should run. ``--bf16 on`` measures it
anyway. Every results file records the CPU model and ``torch.backends.cpu.get_cpu_capability()``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from torch.utils.flop_counter import FlopCounterMode

from sb3_c2f import ARSQ, CQN
from sb3_c2f.common.precision import cpu_model, hardware_info, native_bf16

RESULTS = Path(__file__).parent / "results"
SECTIONS = ("limits", "update", "act", "throughput", "profile")
THROUGHPUT_TASK = "C2F/MW-pick-place-v3"


class SyntheticEnv(gym.Env):
    """Random observations of Meta-World's shapes, for timing only: a 47-d state, or one RGB camera
    (channel last, as the c2f envs give it) with the 8-d proprioception; 8-d actions."""

    def __init__(self, pixels: bool, image_size: int = 84, state_dim: int = 47, action_dim: int = 8) -> None:
        if pixels:
            self.observation_space: spaces.Space = spaces.Dict(
                {
                    "corner": spaces.Box(0, 255, shape=(image_size, image_size, 3), dtype=np.uint8),
                    "proprio": spaces.Box(-1.0, 1.0, shape=(8,), dtype=np.float32),
                }
            )
        else:
            self.observation_space = spaces.Box(-1.0, 1.0, shape=(state_dim,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(action_dim,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        return self.observation_space.sample(), 0.0, False, False, {}


def sync(device: th.device) -> None:
    if device.type == "cuda":
        th.cuda.synchronize(device)


def per_call_ms(fn: Callable[[], Any], n: int, device: th.device) -> float:
    sync(device)
    start = time.perf_counter()
    for _ in range(n):
        fn()
    sync(device)
    return (time.perf_counter() - start) / n * 1000.0


def interleaved(calls: dict[str, tuple[Callable[[], Any], int]], rounds: int, device: th.device) -> dict[str, Any]:
    """Median ms per call of every variant over ``rounds`` rounds, each round running every variant once."""
    for fn, _ in calls.values():  # warm-up (allocator, oneDNN/cuDNN kernel choice)
        fn()
    samples: dict[str, list[float]] = {k: [] for k in calls}
    load = [os.getloadavg()[0]]
    for _ in range(rounds):
        for key, (fn, n) in calls.items():
            samples[key].append(per_call_ms(fn, n, device))
    load.append(os.getloadavg()[0])
    return {"median_ms": {k: statistics.median(v) for k, v in samples.items()}, "rounds_ms": samples, "load": load}


def gflops_of(fn: Callable[[], Any]) -> float:
    """Matmul and convolution GFLOPs of one call, forward and backward."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops() / 1e9


# --- models -------------------------------------------------------------------------------------


def synthetic_episodes(env: SyntheticEnv, n_episodes: int, length: int, seed: int) -> list[dict[str, Any]]:
    """Successful random episodes (a reward of 1 at the end), so that they may enter the demo store."""
    rng = np.random.default_rng(seed)
    env.observation_space.seed(seed)
    assert env.action_space.shape is not None

    def observations() -> Any:
        frames = [env.observation_space.sample() for _ in range(length + 1)]
        if isinstance(env.observation_space, spaces.Dict):
            return {k: np.stack([f[k] for f in frames]) for k in env.observation_space.spaces}
        return np.stack(frames)

    last = np.arange(length) == length - 1
    return [
        {
            "observations": observations(),
            "actions": rng.uniform(-1, 1, size=(length, *env.action_space.shape)).astype(np.float32),
            "rewards": last.astype(np.float32),
            "terminations": last,
            "truncations": np.zeros(length, dtype=bool),
        }
        for _ in range(n_episodes)
    ]


def c2f_model(algo: type[CQN] | type[ARSQ], pixels: bool, args: argparse.Namespace, device: str, **kwargs: Any) -> Any:
    """CQN or ARSQ at the shapes above, its online store filled with random steps and its demo store
    with random successful episodes (so a batch has its BC rows)."""
    env = SyntheticEnv(pixels, args.image_size)
    model = algo(
        "MultiInputPolicy" if pixels else "MlpPolicy",
        env,
        batch_size=args.batch,
        demo_batch_size=args.batch,
        buffer_size=4 * args.batch + 1000,
        policy_kwargs={"net_arch": list(args.net_arch)},
        learning_starts=2 * args.batch,
        device=device,
        seed=0,
        **kwargs,
    )
    episodes: Any = synthetic_episodes(env, 8, max(args.batch // 8, 4), seed=0)
    model.add_demonstrations(episodes, as_demos=True)
    return filled(model, 2 * args.batch)


def sac_model(args: argparse.Namespace, device: str) -> SAC:
    """SB3's SAC with the same widths and the total batch of the CQN update (online + demo rows)."""
    model = SAC(
        "MlpPolicy",
        SyntheticEnv(False),
        batch_size=2 * args.batch,
        learning_starts=2 * args.batch,
        policy_kwargs={"net_arch": list(args.net_arch)},
        device=device,
        seed=0,
    )
    return filled(model, 2 * args.batch)


def filled(model: Any, n: int) -> Any:
    """``model`` after ``n`` random env steps (no update: ``learning_starts`` is ``n``), silent logger."""
    model.set_logger(configure(None, []))
    model.learn(n)
    return model


def with_setting(obj: Any, name: str, value: Any, fn: Callable[[], Any]) -> Callable[[], Any]:
    """``fn`` run with ``obj.<name> = value``, restored afterwards."""

    def run() -> Any:
        default = getattr(obj, name)
        setattr(obj, name, value)
        try:
            return fn()
        finally:
            setattr(obj, name, default)

    return run


# --- sections -----------------------------------------------------------------------------------


def dtypes(args: argparse.Namespace) -> tuple[th.dtype, ...]:
    """The precisions measured: fp32, and bf16 where ``--bf16`` resolved to on."""
    return (th.float32, th.bfloat16) if args.measure_bf16 else (th.float32,)


def section_limits(args: argparse.Namespace, device: th.device) -> dict[str, Any]:
    """GFLOP/s of a large matmul and of the encoder's four convolutions (forward) at the update's batch."""
    out: dict[str, Any] = {}
    n = args.gemm_size
    for dtype in dtypes(args):
        a, b = th.randn(n, n, device=device, dtype=dtype), th.randn(n, n, device=device, dtype=dtype)
        ms = interleaved({"mm": (partial(th.matmul, a, b), 3)}, args.rounds, device)["median_ms"]["mm"]
        out[f"matmul_{n}_{str(dtype)[6:]}_gflops"] = 2 * n**3 / ms / 1e6
    rows, size, channels, last = 2 * args.batch, args.image_size, (32, 64, 128, 256), 3
    x = th.randn(rows, last, size, size, device=device).contiguous(memory_format=th.channels_last)
    convs = []
    for c in channels:
        w = th.randn(c, last, 4, 4, device=device).contiguous(memory_format=th.channels_last)
        convs.append((x, w))
        x = F.conv2d(x, w, stride=2, padding=1)
        last = c
    for dtype in dtypes(args):
        cast = [(x.to(dtype), w.to(dtype)) for x, w in convs]

        def encoder_convs(cast: list[tuple[th.Tensor, th.Tensor]] = cast) -> None:
            for x, w in cast:
                F.conv2d(x, w, stride=2, padding=1)

        ms = interleaved({"conv": (encoder_convs, 1)}, args.rounds, device)["median_ms"]["conv"]
        out[f"encoder_convs_{str(dtype)[6:]}_gflops"] = gflops_of(encoder_convs) / ms * 1000
    return out


def section_update(args: argparse.Namespace, device: th.device) -> dict[str, Any]:
    models = {
        "pixel_cqn": c2f_model(CQN, True, args, str(device)),
        "state_cqn": c2f_model(CQN, False, args, str(device)),
        "state_arsq": c2f_model(ARSQ, False, args, str(device)),
        # The cheaper CQN critic: both dueling heads on one stream.
        "state_cqn_shared_body": c2f_model(CQN, False, args, str(device), shared_dueling_body=True),
    }
    calls: dict[str, tuple[Callable[[], Any], int]] = {}
    for key, model in models.items():
        n = args.updates // (4 if key.startswith("pixel") else 1) or 1
        train = lambda m=model: m.train(1, args.batch)  # noqa: E731
        calls[f"{key}/fp32"] = (train, n)
        if args.measure_bf16:
            calls[f"{key}/bf16"] = (with_setting(model, "mixed_precision", True, train), n)
    sac = sac_model(args, str(device))
    calls["state_sac/fp32"] = (lambda: sac.train(1, 2 * args.batch), args.updates)
    timed = interleaved(calls, args.rounds, device)
    med = timed["median_ms"]
    flops = {k: gflops_of(calls[f"{k}/fp32"][0]) for k in (*models, "state_sac")}
    return {
        **timed,
        "gflop_per_update": flops,
        "achieved_gflops": {k: flops[k.split("/")[0]] / ms * 1000 for k, ms in med.items()},
        "ratios": {
            "state_cqn_over_sac": med["state_cqn/fp32"] / med["state_sac/fp32"],
            "state_cqn_shared_body_over_sac": med["state_cqn_shared_body/fp32"] / med["state_sac/fp32"],
            "state_arsq_over_cqn": med["state_arsq/fp32"] / med["state_cqn/fp32"],
            **(
                {
                    "state_cqn_bf16_over_sac": med["state_cqn/bf16"] / med["state_sac/fp32"],
                    "state_cqn_shared_body_bf16_over_sac": med["state_cqn_shared_body/bf16"] / med["state_sac/fp32"],
                    "state_arsq_over_cqn_bf16": med["state_arsq/bf16"] / med["state_cqn/bf16"],
                }
                if args.measure_bf16
                else {}
            ),
            "flop_state_cqn_over_sac": flops["state_cqn"] / flops["state_sac"],
            "flop_state_cqn_shared_body_over_sac": flops["state_cqn_shared_body"] / flops["state_sac"],
        },
    }


def section_act(args: argparse.Namespace, device: th.device) -> dict[str, Any]:
    calls: dict[str, tuple[Callable[[], Any], int]] = {}
    for pixels in (False, True):
        for algo in (CQN, ARSQ):
            model = c2f_model(algo, pixels, args, str(device))
            obs = model.env.observation_space.sample()
            obs = {k: np.moveaxis(v, 0, -1) if v.ndim == 3 else v for k, v in obs.items()} if pixels else obs
            key = f"{'pixel' if pixels else 'state'}_{algo.__name__.lower()}"
            calls[f"{key}/stochastic"] = (partial(model.predict, obs), args.predicts)
            calls[f"{key}/deterministic"] = (partial(model.predict, obs, deterministic=True), args.predicts)
    timed = interleaved(calls, args.rounds, device)
    med = timed["median_ms"]
    ratios = {
        f"{obs}_{mode}": med[f"{obs}_arsq/{mode}"] / med[f"{obs}_cqn/{mode}"]
        for obs in ("state", "pixel")
        for mode in ("stochastic", "deterministic")
    }
    return {**timed, "ratios_arsq_over_cqn": ratios}


def section_throughput(args: argparse.Namespace, device: th.device) -> dict[str, Any]:
    """Env steps per second of ``learn()`` with the benchmark's configs, after a warm-up chunk."""
    import c2f_envs
    from sb3_c2f.benchmark import algos

    c2f_envs.register_envs()
    task = args.throughput_task
    demos = c2f_envs.generate_demos(task, args.throughput_demos, seed=0)
    out: dict[str, Any] = {"task": task, "steps": args.throughput_steps, "steps_per_second": {}}
    for name in ("cqn", "arsq", "sac"):
        hyperparams, factory, algo_demos = algos.prepare(name, task, demos)
        model = algos.build_model(
            name, factory(), hyperparams, algo_demos, seed=0, budget=2 * args.throughput_steps, device=str(device)
        )
        model.learning_starts = 0
        model.set_logger(configure(None, []))
        model.learn(max(args.throughput_steps // 10, 1))  # warm-up: first updates, allocator
        sync(device)
        start = time.perf_counter()
        model.learn(args.throughput_steps, reset_num_timesteps=False)
        sync(device)
        out["steps_per_second"][name] = args.throughput_steps / (time.perf_counter() - start)
    out["load"] = os.getloadavg()[0]
    return out


#: Operator kinds of the profile table, by ATen name.
KINDS = {
    "matmul": ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm", "aten::addmv", "aten::mv", "aten::dot"),
    "convolution": ("convolution_backward", "mkldnn_convolution", "cudnn_convolution", "aten::_convolution"),
    "normalisation": ("layer_norm", "group_norm"),
}


def kind_of(name: str) -> str:
    for kind, keys in KINDS.items():
        if any(k in name for k in keys):
            return kind
    return "other ATen ops (elementwise, reductions, copies, indexing)"


def section_profile(args: argparse.Namespace, device: th.device) -> dict[str, Any]:
    """Self time per operator kind for one update; what no operator accounts for is the Python,
    autograd-engine and dispatch overhead."""
    from torch.profiler import ProfilerActivity, profile

    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if device.type == "cuda" else [])
    out: dict[str, Any] = {}
    for key, pixels in (("pixel_cqn", True), ("state_cqn", False)):
        model = c2f_model(CQN, pixels, args, str(device))
        with profile(activities=activities):  # warm-up: the profiler's first start is slow
            model.train(1, args.batch)
        for precision in ("fp32", "bf16") if args.measure_bf16 else ("fp32",):
            model.mixed_precision = precision == "bf16"
            n = args.profile_updates
            sync(device)
            start = time.perf_counter()
            with profile(activities=activities) as prof:
                model.train(n, args.batch)
                sync(device)
            wall = (time.perf_counter() - start) / n * 1000
            times: dict[str, float] = {}
            top: list[tuple[str, float]] = []
            for event in prof.key_averages():
                if not event.key.startswith("aten::"):
                    continue
                self_ms = (
                    (event.self_device_time_total if device.type == "cuda" else event.self_cpu_time_total) / 1000 / n
                )
                kind = kind_of(event.key)
                times[kind] = times.get(kind, 0.0) + self_ms
                top.append((event.key, self_ms))
            if device.type == "cpu":
                times["Python, autograd engine, dispatch (wall time outside ATen ops)"] = max(
                    wall - sum(times.values()), 0.0
                )
            out[f"{key}/{precision}"] = {
                "wall_ms_profiled": wall,
                "ms_by_kind": times,
                "top_ops_ms": dict(sorted(top, key=lambda kv: -kv[1])[:12]),
            }
    return out


def floor(limits: dict[str, float], update: dict[str, Any], gemm_size: int) -> dict[str, Any]:
    """Each update's FLOPs at the device's limit: the lowest time it could take here, per precision."""
    ms = update["median_ms"]
    out: dict[str, Any] = {"floor_ms": {}, "measured_over_floor": {}}
    for key, gflop in update["gflop_per_update"].items():
        workload = "encoder_convs" if key.startswith("pixel") else f"matmul_{gemm_size}"
        for precision, dtype in (("fp32", "float32"), ("bf16", "bfloat16")):
            if f"{key}/{precision}" in ms and f"{workload}_{dtype}_gflops" in limits:
                best = gflop / limits[f"{workload}_{dtype}_gflops"] * 1000
                out["floor_ms"][f"{key}/{precision}"] = best
                out["measured_over_floor"][f"{key}/{precision}"] = ms[f"{key}/{precision}"] / best
    sac = ms["state_sac/fp32"]
    out["state_cqn_floor_over_measured_sac"] = {
        p: out["floor_ms"][f"state_cqn/{p}"] / sac for p in ("fp32", "bf16") if f"state_cqn/{p}" in out["floor_ms"]
    }
    return out


# --- report -------------------------------------------------------------------------------------


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """The lines of a Markdown table: ``header``, its rule, then one line a row of cells."""
    return ["| " + " | ".join(cells) + " |" for cells in (header, ["---"] * len(header), *rows)]


def markdown(results: dict[str, Any]) -> str:
    meta = results["meta"]
    hw = meta["hardware"]
    lines = [
        f"# Training cost on {meta['device_name']}",
        "",
        f"Command: `{meta['command']}` (torch {meta['torch']}, {meta['threads']} CPU thread(s), "
        f"load average {meta['load_start']:.2f} at the start; medians of {meta['args']['rounds']} interleaved rounds).",
        "",
        f"CPU: {hw['cpu_model']}, PyTorch capability `{hw['cpu_capability']}`, native bf16: "
        f"{'yes' if hw['cpu_native_bf16'] else 'no'}; bf16 measured: {'yes' if meta['bf16_measured'] else 'no'}.",
        "",
    ]
    if "limits" in results:
        rows = [(k.replace("_gflops", ""), f"{v:.0f}") for k, v in results["limits"].items()]
        lines += ["## The device's limits", "", *table(("workload", "GFLOP/s"), rows), ""]
    if "update" in results:
        u = results["update"]
        lines += [
            "## ms per gradient update",
            "",
            f"Batch {meta['args']['batch']} online + {meta['args']['batch']} demo rows (SAC: "
            f"{2 * meta['args']['batch']}), MLP {meta['args']['net_arch']}.",
            "",
            "| update | fp32 ms | bf16 ms | GFLOP | GFLOP/s fp32 | GFLOP/s bf16 |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        ms, rate = u["median_ms"], u["achieved_gflops"]
        for key, gflop in u["gflop_per_update"].items():
            bf16 = f"{key}/bf16" in ms  # SAC has no bf16 variant
            cells = [
                f"{ms[f'{key}/fp32']:.1f}",
                f"{ms[f'{key}/bf16']:.1f}" if bf16 else "",
                f"{gflop:.1f}",
                f"{rate[f'{key}/fp32']:.0f}",
                f"{rate[f'{key}/bf16']:.0f}" if bf16 else "",
            ]
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
        lines += ["", *table(("ratio", "value"), [(k, f"{v:.2f}x") for k, v in u["ratios"].items()]), ""]
    if "floor" in results:
        f = results["floor"]
        lines += [
            "## Floor: each update's FLOPs at the device's limit",
            "",
            "The lowest time an update could take here (state: at the matmul rate above; pixels: at the "
            "encoder convolutions' rate), and how far the measured time is from it.",
            "",
            "| update | fp32 floor ms | measured / floor | bf16 floor ms | measured / floor |",
            "| --- | --- | --- | --- | --- |",
        ]
        for key in dict.fromkeys(k.split("/")[0] for k in f["floor_ms"]):
            cells = []
            for name in (f"{key}/fp32", f"{key}/bf16"):  # SAC: fp32 only
                known = name in f["floor_ms"]
                cells += [
                    f"{f['floor_ms'][name]:.1f}" if known else "",
                    f"{f['measured_over_floor'][name]:.2f}x" if known else "",
                ]
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
        ratio = f["state_cqn_floor_over_measured_sac"]
        at_floor = ", ".join(f"{v:.2f}x {p}" for p, v in ratio.items())
        lines += ["", f"State CQN at its floor over SAC as measured: {at_floor}.", ""]
    if "act" in results:
        a = results["act"]
        lines += [
            "## ms per predict (one observation)",
            "",
            "| policy | stochastic | deterministic |",
            "| --- | --- | --- |",
        ]
        for key in sorted({k.split("/")[0] for k in a["median_ms"]}):
            lines.append(
                f"| {key} | {a['median_ms'][f'{key}/stochastic']:.2f} | {a['median_ms'][f'{key}/deterministic']:.2f} |"
            )
        lines += ["", "ARSQ / CQN: " + ", ".join(f"{k} {v:.2f}x" for k, v in a["ratios_arsq_over_cqn"].items()), ""]
    if "throughput" in results:
        t = results["throughput"]
        lines += [
            f"## learn() throughput on {t['task']} (state, zoo configs, {t['steps']} steps)",
            "",
            *table(("algorithm", "env steps/s"), [(k, f"{v:.2f}") for k, v in t["steps_per_second"].items()]),
            "",
        ]
    if "profile" in results:
        lines += ["## Where the time of one update goes (profiler self time, ms)", ""]
        for key, p in results["profile"].items():
            lines.append(f"**{key}** ({p['wall_ms_profiled']:.0f} ms per update under the profiler):")
            lines.append("")
            total = sum(p["ms_by_kind"].values())
            shares = [
                (k, f"{v:.1f}", f"{v / total:.0%}") for k, v in sorted(p["ms_by_kind"].items(), key=lambda kv: -kv[1])
            ]
            lines += [*table(("kind", "ms", "share"), shares), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu", help="cpu, cuda or auto")
    parser.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=SECTIONS)
    parser.add_argument("--batch", type=int, default=256, help="online rows (and as many demo rows) per update")
    parser.add_argument("--net-arch", type=int, nargs="+", default=[512, 512])
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--updates", type=int, default=8, help="state updates per round (pixels: a quarter)")
    parser.add_argument("--predicts", type=int, default=100)
    parser.add_argument("--profile-updates", type=int, default=2)
    parser.add_argument("--gemm-size", type=int, default=4096)
    parser.add_argument("--throughput-task", default=THROUGHPUT_TASK)
    parser.add_argument("--throughput-steps", type=int, default=500)
    parser.add_argument("--throughput-demos", type=int, default=10)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    parser.add_argument(
        "--bf16",
        choices=["auto", "on", "off"],
        default="auto",
        help="measure bf16 variants: auto = only where bf16 is native (sb3_c2f.common.precision.native_bf16)",
    )
    parser.add_argument("--quick", action="store_true", help="tiny shapes and counts: checks that it runs")
    parser.add_argument("--out", default=str(RESULTS), help="folder of cost_<device>.json and .md")
    args = parser.parse_args(argv)
    if args.quick:
        args.batch, args.net_arch, args.image_size, args.rounds = 8, [16, 16], 32, 1
        args.updates, args.predicts, args.profile_updates, args.gemm_size = 1, 2, 1, 64
        args.throughput_task, args.throughput_steps, args.throughput_demos = "C2F/MW-reach-v3", 5, 1
    if args.threads:
        th.set_num_threads(args.threads)
    device = th.device(
        "cuda" if args.device == "auto" and th.cuda.is_available() else args.device.replace("auto", "cpu")
    )
    if device.type == "cuda" and not th.cuda.is_available():
        raise SystemExit("--device cuda: torch sees no CUDA device (torch.cuda.is_available() is False)")
    args.measure_bf16 = args.bf16 == "on" or (args.bf16 == "auto" and native_bf16(device))
    results: dict[str, Any] = {
        "meta": {
            "command": "python benchmarks/cost.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "args": vars(args),
            "torch": th.__version__,
            "threads": th.get_num_threads(),
            "device_name": th.cuda.get_device_name(device) if device.type == "cuda" else cpu_model(),
            "hardware": hardware_info(),
            "bf16_measured": args.measure_bf16,
            "cpu_count": os.cpu_count(),
            "load_start": os.getloadavg()[0],
        }
    }
    sections = {"limits": section_limits, "update": section_update, "act": section_act,
                "throughput": section_throughput, "profile": section_profile}  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in args.sections:
        results[name] = sections[name](args, device)
        print(name, json.dumps({k: v for k, v in results[name].items() if k != "rounds_ms"}), flush=True)
        (out / f"cost_{device.type}.json").write_text(json.dumps(results, indent=2))
    if "limits" in results and "update" in results:
        results["floor"] = floor(results["limits"], results["update"], args.gemm_size)
        (out / f"cost_{device.type}.json").write_text(json.dumps(results, indent=2))
    text = markdown(results)
    (out / f"cost_{device.type}.md").write_text(text + "\n")
    print(text)
    return results


if __name__ == "__main__":
    main()
