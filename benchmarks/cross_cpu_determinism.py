"""Which settings make PyTorch's CPU training bit-identical across kinds of CPU (issue 24's data step)?

The SAC reference runs behind the locomotion datasets drift apart between an AVX2 AMD EPYC and an AVX-512 Intel
Xeon (``results/locomotion_reference_cross_cpu.json``), so a dataset made on one kind of CPU is another dataset on
the other. This script trains one small MLP (SAC's actor shape: 17 -> 256 -> 256 -> 6, Adam, 300 steps, one thread)
in a fresh process under each candidate setting of the two knobs that choose the kernels: ``MKL_CBWR`` (MKL's
conditional numerical reproducibility: ``AVX2`` or ``COMPATIBLE`` code paths whatever the CPU) and
``ATEN_CPU_CAPABILITY`` (PyTorch's own vector kernels), and records a digest of the trained weights. Run it on two
kinds of machine and compare the digests: a setting whose digest is the same on both is a candidate for making the
datasets portable (then check it on a whole SAC run). Result (sessions 22 and 23): no setting gives the same
digest on the Intel Xeon and the AMD EPYC; the datasets are kept portably as their actions instead
(:func:`c2f_envs.datasets.locomotion.save_actions`).

Usage::

    python benchmarks/cross_cpu_determinism.py   # -> benchmarks/results/cross_cpu_determinism_<cpu>.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

from _shared import RESULTS, write_json

#: ``(MKL_CBWR, ATEN_CPU_CAPABILITY)``; None leaves the variable unset (the library's own choice for this CPU).
SETTINGS: list[tuple[str | None, str | None]] = [
    (None, None),
    (None, "avx2"),
    ("AVX2", None),
    ("AVX2", "avx2"),
    ("COMPATIBLE", "avx2"),
    ("COMPATIBLE", "default"),
]


def train_once() -> dict[str, str | float]:
    """The measured workload, in this process: the digest of the weights after 300 Adam steps."""
    import torch as th

    th.manual_seed(0)
    th.set_num_threads(1)
    net = th.nn.Sequential(
        th.nn.Linear(17, 256), th.nn.ReLU(), th.nn.Linear(256, 256), th.nn.ReLU(), th.nn.Linear(256, 6), th.nn.Tanh()
    )
    opt = th.optim.Adam(net.parameters(), lr=3e-4)
    x, y = th.randn(256, 17), th.randn(256, 6).clamp(-1.0, 1.0)
    for _ in range(300):
        loss = ((net(x) - y) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    weights = b"".join(p.detach().numpy().tobytes() for p in net.parameters())
    return {
        "capability": th.backends.cpu.get_cpu_capability(),
        "loss": float(loss.item()),
        "digest": hashlib.sha1(weights).hexdigest(),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", default=None, help="results file (default: results/cross_cpu_determinism_<cpu>.json)")
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(train_once()))
        return {}
    from sb3_c2f.common.precision import hardware_info
    from sb3_c2f.common.utils import source_commit

    rows = []
    for cbwr, capability in SETTINGS:
        env = {k: v for k, v in os.environ.items() if k not in ("MKL_CBWR", "ATEN_CPU_CAPABILITY")}
        env.update({k: v for k, v in (("MKL_CBWR", cbwr), ("ATEN_CPU_CAPABILITY", capability)) if v is not None})
        cmd = [sys.executable, __file__, "--child"]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        rows.append({"MKL_CBWR": cbwr, "ATEN_CPU_CAPABILITY": capability, **json.loads(done.stdout.splitlines()[-1])})
        print(rows[-1], flush=True)
    hardware = hardware_info()
    record = {
        "command": "python benchmarks/cross_cpu_determinism.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "commit": source_commit(),
        "hardware": hardware,
        "rows": rows,
    }
    tag = re.sub(r"[^a-z0-9]+", "_", f"{hardware['cpu_model']} {hardware['cpu_capability']}".lower()).strip("_")
    out = Path(args.out) if args.out else RESULTS / f"cross_cpu_determinism_{tag}.json"
    write_json(out, record)
    print(f"-> {out}")
    return record


if __name__ == "__main__":
    main()
