"""What ``mixed_precision=True`` costs where bf16 is not native: one state CQN update, fp32 against bf16.

The update of ``benchmarks/cost.py`` (Meta-World shapes: 47-d state, 8-d action, 3 levels x 5 bins,
512 x 512, 256 online + 256 demo rows), timed alternately in fp32 and under bf16 autocast in one
process. On a CPU without AMX or AVX-512 BF16 PyTorch emulates the bf16 products, and this is the
slowdown that :mod:`sb3_c2f.common.precision` warns about (and that ``mixed_precision="auto"`` avoids).
Also the rate of one 1024 x 1024 matmul in each precision.

Usage::

    python benchmarks/bf16_emulated.py --threads 1   # -> benchmarks/results/bf16_emulated.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import torch as th

sys.path.insert(0, str(Path(__file__).parent))
import cost  # noqa: E402  (the benchmark's model builder)

from sb3_c2f import CQN  # noqa: E402
from sb3_c2f.common.precision import hardware_info  # noqa: E402
from sb3_c2f.common.utils import source_commit  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--out", default=str(cost.RESULTS / "bf16_emulated.json"))
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    warnings.simplefilter("ignore")  # the warning this script measures the reason for
    shapes = argparse.Namespace(batch=args.batch, net_arch=[512, 512], image_size=84)
    model = cost.c2f_model(CQN, False, shapes, "cpu")
    seconds: dict[str, list[float]] = {"fp32": [], "bf16": []}
    for _ in range(args.rounds):
        for name in seconds:
            model.mixed_precision = name == "bf16"
            model.train(1, args.batch)  # warm-up of this precision
            start = time.perf_counter()
            model.train(1, args.batch)
            seconds[name].append(time.perf_counter() - start)
    median = {k: statistics.median(v) for k, v in seconds.items()}
    matmul_gflops = {}
    for dtype in (th.float32, th.bfloat16):
        a, b = th.randn(1024, 1024, dtype=dtype), th.randn(1024, 1024, dtype=dtype)
        a @ b  # warm-up
        start = time.perf_counter()
        a @ b
        matmul_gflops[str(dtype)[6:]] = 2 * 1024**3 / (time.perf_counter() - start) / 1e9
    out = {
        "command": "python benchmarks/bf16_emulated.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "commit": source_commit(),
        "hardware": hardware_info(),
        "threads": th.get_num_threads(),
        "load_start": os.getloadavg()[0],
        "seconds_per_update": seconds,
        "median_seconds": median,
        "bf16_over_fp32": median["bf16"] / median["fp32"],
        "matmul_1024_gflops": matmul_gflops,
    }
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
