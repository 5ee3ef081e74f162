"""Per-step cost of ``learn()`` over a run: does it stay flat? (regression check for issue 15)

Trains each algorithm on a Meta-World task (state observations, scripted demos) for
``--chunks`` x ``--chunk`` env steps after a warm-up chunk, calling
``learn(chunk, reset_num_timesteps=False)`` and timing each call. A run passes when the
per-step cost of the last chunk is at most ``--max-growth`` (1.2) times that of the first chunk
after warm-up. The per-step cost is then compared with its parts measured in isolation on the
final model: one update (``train``), one stochastic ``predict`` and one env step.

Costs are CPU time of this process (``time.process_time``, one torch thread by default), so that
other jobs on a shared machine do not show up as growth; wall-clock is recorded as well. CPU time
still moves with the load on a machine whose cores are hyperthreads, so a fixed reference workload is
timed next to every chunk and the pass is judged on chunk / reference (``--raw``: on raw CPU ms). A last
check times the final model's update with the CPU's flush-to-zero mode on and off
(``torch.set_flush_denormal``): a ratio well above 1 means subnormal floats, the cause of issue 15.

``--plain-logsumexp`` adds an ARSQ run with ``torch.logsumexp`` in place of the floored one
(the code before the fix), to show the mechanism: subnormal floats in the backward pass.

Usage::

    python benchmarks/learn_cost.py      # writes benchmarks/results/learn_cost.{json,md}

"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch as th
from _shared import add_numbers

import c2f_envs
import sb3_c2f.arsq.policies as arsq_policies
from sb3_c2f import ARSQ, CQN

RESULTS = Path(__file__).parent / "results"
ALGOS = {"cqn": CQN, "arsq": ARSQ}


def settings(batch: int, width: int, seed: int) -> dict[str, Any]:
    """The settings of the issue's report: 128 + 128 rows, learning from the first step, 256 x 256."""
    return {
        "batch_size": batch,
        "demo_batch_size": batch,
        "learning_starts": 0,
        "policy_kwargs": {"net_arch": [width, width]},
        "seed": seed,
    }


def cpu_ms(fn: Any, n: int) -> float:
    """CPU ms per call of ``fn`` over ``n`` calls."""
    start = time.process_time()
    for _ in range(n):
        fn()
    return (time.process_time() - start) / n * 1000


class Reference:
    """A fixed workload (an MLP update of the same width on a fixed batch) timed next to every chunk.

    Its cost does not depend on the model, so its changes over a run are the machine's (on a 2-core
    machine, often two hyperthreads of one core, a job on the other core slows this one by 10-30% in
    CPU time too). Chunk costs divided by it show growth that is the model's own.
    """

    def __init__(self, width: int, batch: int, n: int = 20) -> None:
        gen = th.Generator().manual_seed(0)
        self.net = th.nn.Sequential(
            th.nn.Linear(width, width), th.nn.ReLU(), th.nn.Linear(width, width), th.nn.ReLU(), th.nn.Linear(width, 1)
        )
        self.x = th.randn(2 * batch, width, generator=gen)
        self.opt = th.optim.SGD(self.net.parameters(), lr=0.0)  # lr 0: the weights, and so the cost, never change
        self.n = n

    def step(self) -> None:
        self.opt.zero_grad()
        self.net(self.x).square().mean().backward()
        self.opt.step()

    def ms(self) -> float:
        """CPU ms of one reference update."""
        return cpu_ms(self.step, self.n)


def pieces(total: int, size: int) -> list[int]:
    """``total`` split into pieces of ``size`` (the last one shorter)."""
    return [min(size, total - start) for start in range(0, total, size)]


def time_parts(model: Any, env_id: str, batch: int, n: int) -> dict[str, float]:
    """CPU ms of one update, one stochastic predict and one env step, each alone, and the update
    with flush-to-zero on (subnormal floats become zeros: no slow path)."""
    update = cpu_ms(lambda: model.train(gradient_steps=1, batch_size=batch), n)
    th.set_flush_denormal(True)
    update_ftz = cpu_ms(lambda: model.train(gradient_steps=1, batch_size=batch), n)
    th.set_flush_denormal(False)
    env = gym.make(env_id)
    obs, _ = env.reset(seed=123)
    predict = cpu_ms(lambda: model.predict(obs, deterministic=False), 5 * n)
    state = {"obs": obs}

    def step() -> None:
        state["obs"], _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            state["obs"], _ = env.reset()

    env_step = cpu_ms(step, 5 * n)
    env.close()
    return {
        "update_ms": update,
        "predict_ms": predict,
        "env_step_ms": env_step,
        "update_ftz_ms": update_ftz,
        "subnormal_slowdown": update / update_ftz,
    }


def run(name: str, algo: str, env_id: str, demos: list, args: argparse.Namespace) -> dict[str, Any]:
    model = ALGOS[algo]("MlpPolicy", env_id, demonstrations=demos, **settings(args.batch, args.width, args.seed))
    reference = Reference(args.width, args.batch)
    warmup_ms = cpu_ms(lambda: model.learn(args.warmup, reset_num_timesteps=False), 1) / args.warmup
    chunk_ms, wall_ms, ref_ms = [], [], []
    for i in range(args.chunks):
        # The chunk is learned in pieces with the reference timed between them, so that the reference
        # samples the machine's load all through the chunk, not only at its ends.
        learn_cpu, learn_wall, refs = 0.0, 0.0, [reference.ms()]
        for piece in pieces(args.chunk, args.ref_every):
            start = time.perf_counter()
            learn_cpu += cpu_ms(lambda: model.learn(piece, reset_num_timesteps=False), 1)  # noqa: B023
            learn_wall += time.perf_counter() - start
            refs.append(reference.ms())
        chunk_ms.append(learn_cpu / args.chunk)
        wall_ms.append(learn_wall / args.chunk * 1000)
        ref_ms.append(sum(refs) / len(refs))
        print(
            f"{name}: chunk {i + 1}/{args.chunks}: {chunk_ms[-1]:.1f} CPU ms/step ({wall_ms[-1]:.1f} wall), "
            f"reference {ref_ms[-1]:.2f} ms"
        )
    parts = time_parts(model, env_id, args.batch, args.parts_n)
    parts_sum = parts["update_ms"] + parts["predict_ms"] + parts["env_step_ms"]
    growth = chunk_ms[-1] / chunk_ms[0]
    relative = [c / r for c, r in zip(chunk_ms, ref_ms, strict=True)]
    relative_growth = relative[-1] / relative[0]
    return {
        "algo": algo,
        "warmup_ms_per_step": warmup_ms,
        "chunk_ms_per_step": chunk_ms,
        "chunk_wall_ms_per_step": wall_ms,
        "reference_ms": ref_ms,
        "chunk_over_reference": relative,
        "growth_last_over_first": growth,
        "growth_over_reference": relative_growth,
        "passes": (growth if args.raw else relative_growth) <= args.max_growth,
        **parts,
        "parts_sum_ms": parts_sum,
        "last_chunk_over_parts": chunk_ms[-1] / parts_sum,
        "episodes": len(model.ep_info_buffer),
        "demo_rows_end": model.replay_buffer.n_demo_rows,
        "relabelled_episodes": model.replay_buffer.n_relabelled,
    }


def markdown(results: dict[str, Any]) -> str:
    a = results["args"]
    lines = [
        "# learn() cost over a run (issue 15)",
        "",
        f"`python benchmarks/learn_cost.py` on `{a['env']}` (state, {a['demos']} scripted demos, "
        f"{a['batch']} online + {a['batch']} demo rows, {a['width']}x{a['width']}, learning_starts=0, "
        f"seed {a['seed']}), torch threads {results['torch_threads']}, load average "
        f"{results['loadavg_start'][0]:.2f} at the start. A {a['warmup']}-step warm-up, then {a['chunks']} chunks of "
        f"{a['chunk']} steps, each one `learn(chunk, reset_num_timesteps=False)`; parts timed alone on the final "
        "model (update: `train`, predict: stochastic, one observation; env step: random actions). All costs are "
        "CPU ms of the process (one torch thread), so other jobs on the machine do not show as growth; "
        "FTZ: the final update with `torch.set_flush_denormal(True)` (subnormal floats flushed to zero). "
        f"Reference: a fixed MLP update of the same width timed every {a['ref_every']} env steps through each "
        "chunk; its cost changes "
        "only with the machine's load (a job on the other hyperthread slows this one's CPU time too), so "
        "chunk / reference shows the growth that is the model's own. "
        + ("Pass: raw CPU growth." if a.get("raw") else "Pass: growth relative to the reference."),
        "",
        "| run | CPU ms/step per chunk | reference ms per chunk | last / first (raw) | last / first (over "
        f"reference) | passes (<= {a['max_growth']}x) | update ms | predict ms | env step ms | sum of parts "
        "| last chunk / parts | update / update with FTZ |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results["runs"].items():
        chunks = ", ".join(f"{x:.0f}" for x in r["chunk_ms_per_step"])
        refs = ", ".join(f"{x:.2f}" for x in r["reference_ms"])
        lines.append(
            f"| {name} | {chunks} | {refs} | {r['growth_last_over_first']:.2f}x | {r['growth_over_reference']:.2f}x | "
            f"{'yes' if r['passes'] else 'NO'} | "
            f"{r['update_ms']:.1f} | {r['predict_ms']:.2f} | {r['env_step_ms']:.2f} | {r['parts_sum_ms']:.1f} | "
            f"{r['last_chunk_over_parts']:.2f}x | {r['subnormal_slowdown']:.2f}x |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="C2F/MW-pick-place-v3")
    parser.add_argument("--algos", nargs="+", default=["cqn", "arsq"], choices=sorted(ALGOS))
    add_numbers(parser, demos=10, batch=128, width=256, seed=0, warmup=200, chunk=400, chunks=5)
    parser.add_argument("--ref-every", type=int, default=50, help="env steps between reference timings")
    parser.add_argument("--parts-n", type=int, default=20, help="updates timed alone (5x as many predicts/steps)")
    parser.add_argument("--max-growth", type=float, default=1.2)
    parser.add_argument(
        "--raw", action="store_true", help="judge growth on raw CPU ms (default: relative to the reference workload)"
    )
    parser.add_argument("--plain-logsumexp", action="store_true", help="also run ARSQ as before the fix")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: leaves the other core alone)")
    parser.add_argument("--out", default=str(RESULTS / "learn_cost"))
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    demos = c2f_envs.generate_demos(args.env, args.demos, seed=args.seed)
    results: dict[str, Any] = {
        "args": vars(args),
        "torch_threads": th.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "loadavg_start": os.getloadavg(),
        "runs": {},
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    def write() -> None:  # after every run, so that a long run's results are not lost with a later one
        results["loadavg_end"] = os.getloadavg()
        out.with_suffix(".json").write_text(json.dumps(results, indent=2, default=float))
        out.with_suffix(".md").write_text(markdown(results))

    for algo in args.algos:
        results["runs"][algo] = run(algo, algo, args.env, demos, args)
        write()
    if args.plain_logsumexp:
        fixed = arsq_policies.floored_logsumexp
        arsq_policies.floored_logsumexp = th.logsumexp  # type: ignore[assignment]
        try:
            results["runs"]["arsq, plain logsumexp (before the fix)"] = run("arsq-plain", "arsq", args.env, demos, args)
        finally:
            arsq_policies.floored_logsumexp = fixed
        write()
    print(markdown(results))
    failed = [name for name, r in results["runs"].items() if r["passes"] is False and "before" not in name]
    verdict = f"FAILED: {failed}" if failed else "all flat"
    print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.md')}; {verdict}")
    raise SystemExit(1 if failed else 0)


if __name__ == "__main__":
    main()
