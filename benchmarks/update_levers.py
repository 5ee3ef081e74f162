"""Issue 29's remaining levers on a state CQN update, measured: the fused AdamW step and a foreach Polyak update
(and why ``torch.compile`` of the update step is not among them yet).

One process, the variants interleaved round by round (other load on the machine affects all alike; the load
average is recorded), at ``benchmarks/cost.py``'s state shapes (47-d observation, 8-d action, 3 levels x 5 bins,
``--width`` x ``--width`` MLPs, ``--batch`` online + ``--batch`` demo rows):

- ``eager``: ``model.train(1, batch)`` as shipped;
- ``fused_adamw``: the same with the same AdamW settings, its step fused (``fused=True``: one kernel for every
  parameter).

``--compile`` adds ``compiled``: the model's ``_update`` (networks, losses, backward, optimizer step, target
update) through ``torch.compile``. As the code stands it recompiles at every update (Dynamo guards on the update
counters the loss guard reads, and on the data-dependent number of demo rows), so it is far slower than eager;
it is measured only on request, to show that. A compiled path needs the loss written as a pure function of the
batch first.

Checked: every variant's first update on the same batch gives the eager loss (within ``1e-4`` relative).
Also timed alone: the AdamW step (default, foreach, fused) and the Polyak update (SB3's ``polyak_update``, one
``torch._foreach_lerp_``) over the critic's parameters.

Usage::

    python benchmarks/update_levers.py                  # results/update_levers.{json,md}
    python benchmarks/update_levers.py --quick --out /tmp
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import torch as th
from _shared import RESULTS, add_numbers, run_meta, write_json
from cost import c2f_model, interleaved
from stable_baselines3.common.utils import polyak_update

from sb3_c2f import CQN
from sb3_c2f.common.precision import hardware_info

VARIANTS = ("eager", "fused_adamw")


def build(variant: str, args: argparse.Namespace) -> tuple[CQN, float]:
    """A state CQN for ``variant`` and the seconds of its first update (compile included)."""
    shapes = argparse.Namespace(batch=args.batch, net_arch=(args.width, args.width), image_size=84)
    model = c2f_model(CQN, False, shapes, "cpu")
    if "fused" in variant:  # the same AdamW and settings, its step fused
        opt = model.policy.optimizer
        model.policy.optimizer = type(opt)([{**g, "fused": True} for g in opt.param_groups])
    if variant == "compiled":
        model._update = th.compile(model._update)  # type: ignore[method-assign]
    start = time.perf_counter()
    model.train(1, args.batch)
    return model, time.perf_counter() - start


def first_loss(model: CQN, state: dict[str, Any], batch: Any) -> float:
    """The loss of one update of ``model`` from the network ``state`` on ``batch``."""
    model.policy.load_state_dict(state)
    return float(model._update(batch)["loss"])


def step_parts(model: CQN, rounds: int) -> dict[str, float]:
    """The AdamW step and the Polyak update alone, over the critic's parameters (random gradients)."""
    params, targets = list(model.critic.parameters()), list(model.critic_target.parameters())
    copies = [p.detach().clone().requires_grad_(True) for p in params]
    for p in copies:
        p.grad = th.randn_like(p)
    opts = {
        "default": th.optim.AdamW(copies, lr=1e-4, weight_decay=0.1),
        "foreach": th.optim.AdamW(copies, lr=1e-4, weight_decay=0.1, foreach=True),
        "fused": th.optim.AdamW(copies, lr=1e-4, weight_decay=0.1, fused=True),
    }
    target_copies = [t.detach().clone() for t in targets]

    def lerp() -> None:
        with th.no_grad():
            th._foreach_lerp_(target_copies, copies, 0.02)

    calls: dict[str, tuple[Callable[[], Any], int]] = {f"adamw_{k}": (o.step, 20) for k, o in opts.items()}
    calls["polyak_sb3"] = (lambda: polyak_update(copies, target_copies, 0.02), 20)
    calls["polyak_foreach_lerp"] = (lerp, 20)
    return interleaved(calls, rounds, th.device("cpu"))["median_ms"]


def markdown(results: dict[str, Any]) -> str:
    meta, ms = results["meta"], results["update_ms"]
    args = meta["args"]
    lines = [
        "# Issue 29's levers on a state CQN update",
        "",
        f"Command: `{meta['command']}` (commit `{meta['commit'][:7]}`, torch {meta['torch']}, "
        f"{meta['threads']} thread(s), CPU {results['hardware'].get('cpu_model')}, "
        f"`{results['hardware'].get('cpu_capability')}`, load average {results['load'][0]:.2f} at the start and "
        f"{results['load'][1]:.2f} at the end; batch {args['batch']} + {args['batch']} rows, "
        f"{args['width']} x {args['width']}, medians of {args['rounds']} interleaved rounds).",
        "",
        "| variant | ms per update | / eager | first update s | loss of the first update |",
        "| --- | --- | --- | --- | --- |",
    ]
    for v in ms:
        lines.append(
            f"| {v} | {ms[v]:.1f} | {ms[v] / ms['eager']:.3f}x | {results['first_update_s'][v]:.1f} "
            f"| {results['first_loss'][v]:.6f} |"
        )
    lines += ["", "| part alone | ms |", "| --- | --- |"]
    lines += [f"| {k} | {v:.2f} |" for k, v in results["parts_ms"].items()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_numbers(parser, batch=256, width=512, rounds=5, updates=5, threads=1)
    parser.add_argument("--quick", action="store_true", help="tiny shapes and one round (what the tests run)")
    parser.add_argument("--compile", action="store_true", help="also time torch.compile of the whole update")
    parser.add_argument("--out", default=str(RESULTS))
    args = parser.parse_args(argv)
    if args.quick:
        args.batch, args.width, args.rounds, args.updates = 16, 32, 1, 1
    th.set_num_threads(args.threads)
    load_start = os.getloadavg()[0]
    models, first_s = {}, {}
    for v in (*VARIANTS, "compiled") if args.compile else VARIANTS:
        models[v], first_s[v] = build(v, args)
        print(f"{v}: first update {first_s[v]:.1f} s", flush=True)
    th.manual_seed(0)
    batch = models["eager"].replay_buffer.sample(2 * args.batch)
    state = {k: t.clone() for k, t in models["eager"].policy.state_dict().items()}
    losses = {v: first_loss(m, state, batch) for v, m in models.items()}
    for v, loss in losses.items():
        if abs(loss - losses["eager"]) > 1e-4 * max(abs(losses["eager"]), 1e-8):
            raise AssertionError(f"{v}: loss {loss} differs from eager {losses['eager']}")
    calls: dict[str, tuple[Callable[[], Any], int]] = {
        v: (partial(m.train, 1, args.batch), args.updates) for v, m in models.items()
    }
    update_ms = interleaved(calls, args.rounds, th.device("cpu"))["median_ms"]
    results = {
        "meta": run_meta(args),
        "hardware": hardware_info(),
        "load": [load_start, os.getloadavg()[0]],
        "update_ms": update_ms,
        "first_update_s": first_s,
        "first_loss": losses,
        "parts_ms": step_parts(models["eager"], args.rounds),
    }
    out = Path(args.out)
    write_json(out / "update_levers.json", results)
    (out / "update_levers.md").write_text(markdown(results))
    print(markdown(results))
    return results


if __name__ == "__main__":
    main()
