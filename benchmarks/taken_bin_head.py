"""Issue 29's lever "only the taken bin's distribution in the online pass", measured on the critic's head.

CQN's advantage head maps each (row, level) hidden vector to ``dims x bins x atoms`` logits; the TD loss
reads only the taken bin's ``atoms`` per (row, level, dim). Two exact ways to get them:

- ``dense``: the full head (one matmul) and a gather of the taken bins (what ``CQN._update`` does);
- ``taken_only``: gather each cell's ``atoms x hidden`` weight block first and multiply only those (5x
  fewer multiply-adds at 5 bins, but a gathered weight tensor per cell instead of one shared matrix).

Both give the same values and gradients (checked here); the script times forward + backward of each at
the benchmark's shapes (128 + 128 rows, 3 levels, 4 dims, 5 bins, 51 atoms, 256 hidden) and writes
``benchmarks/results/taken_bin_head.json``::

    python benchmarks/taken_bin_head.py [--threads 1] [--rows 256] [--hidden 256]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import torch as th
from _shared import add_numbers

RESULTS = Path(__file__).parent / "results"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_numbers(p, threads=1, rows=256, levels=3, dims=4, bins=5, atoms=51, hidden=256, repeats=10)
    p.add_argument("--out", default=str(RESULTS / "taken_bin_head.json"))
    a = p.parse_args(argv)
    th.set_num_threads(a.threads)
    th.manual_seed(0)
    load = os.getloadavg()[0]
    cells, d, b, k, h = a.rows * a.levels, a.dims, a.bins, a.atoms, a.hidden
    x = th.randn(cells, h, requires_grad=True)
    w = th.randn(d * b * k, h, requires_grad=True)
    idx = th.randint(0, b, (cells, d))

    def dense() -> th.Tensor:
        out = (x @ w.t()).view(cells, d, b, k)
        return out.gather(2, idx.view(cells, d, 1, 1).expand(-1, -1, 1, k)).squeeze(2)

    def taken_only() -> th.Tensor:
        blocks = w.view(d, b, k, h)[th.arange(d).view(1, d), idx]  # [cells, dims, atoms, hidden]
        return th.einsum("ch,cdkh->cdk", x, blocks)

    grads = []
    for f in (dense, taken_only):
        x.grad = w.grad = None
        f().square().sum().backward()
        grads.append((x.grad.clone(), w.grad.clone()))
    same = all(th.allclose(g0, g1, rtol=1e-4, atol=1e-3) for g0, g1 in zip(*grads, strict=True))
    if not same:
        raise SystemExit("the two heads' gradients differ: the comparison is void")
    ms = {}
    for f in (dense, taken_only):
        for _ in range(2):
            f().sum().backward()
        start = time.perf_counter()
        for _ in range(a.repeats):
            f().sum().backward()
        ms[f.__name__] = round((time.perf_counter() - start) / a.repeats * 1000, 2)
    from sb3_c2f.common.precision import hardware_info

    result = {
        "command": "python benchmarks/taken_bin_head.py " + " ".join(argv or []),
        "shapes": {k_: getattr(a, k_) for k_ in ("rows", "levels", "dims", "bins", "atoms", "hidden")},
        "threads": a.threads,
        "load_average_at_start": round(load, 2),
        "hardware": hardware_info(),
        "ms_forward_backward": ms,
        "taken_only_over_dense": round(ms["taken_only"] / ms["dense"], 2),
        "gradients_equal": same,
    }
    Path(a.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
