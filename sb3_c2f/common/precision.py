"""Which hardware runs bf16 natively, and what ``mixed_precision`` means on it.

bf16 autocast pays only where the matrix units take bf16 directly: CUDA GPUs with bf16, and CPUs
with AMX or AVX-512 BF16. Elsewhere PyTorch emulates bf16 products, and they get much slower,
not faster: on an AMD EPYC with AVX2 only (``torch.backends.cpu.get_cpu_capability()`` =
``"AVX2"``) a 1024 x 1024 bf16 matmul ran 46x slower than in fp32 and one state CQN update under
bf16 autocast took 8.7x its fp32 time (19.6 s against 2.3 s, one thread on a loaded machine,
``benchmarks/bf16_emulated.py``; issue 29 reports 24x on another such CPU). Hence
``mixed_precision="auto"``: bf16 where it is native, fp32 otherwise.
"""

from __future__ import annotations

import functools
import platform
import warnings
from typing import Any

import torch as th

#: Values of ``mixed_precision``: off, on, or on only where bf16 is native (:func:`native_bf16`).
MIXED_PRECISION_MODES = (False, True, "auto")

#: What ``mixed_precision=True`` cost on CPUs without native bf16 (AVX2 AMD EPYCs; see the module docstring).
EMULATED_BF16_SLOWDOWN = "a state CQN update took 8-24x its fp32 time"


@functools.lru_cache(maxsize=1)
def _cpu_features() -> dict[str, Any]:
    getter = getattr(getattr(th._C, "_cpu", None), "_get_cpu_capability", None)
    try:
        return dict(getter()) if getter is not None else {}
    except Exception:  # a private API: never let a probe break training
        return {}


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; PyTorch's or the platform's name elsewhere)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return str(_cpu_features().get("cpu_name") or platform.processor() or platform.machine())


def cpu_has_native_bf16() -> bool:
    """True on a CPU with AMX-BF16 or AVX-512 BF16 (the instructions that take bf16 products natively)."""
    features = _cpu_features()
    return bool(features.get("amx_bf16") or features.get("avx512_bf16"))


def native_bf16(device: th.device | str) -> bool:
    """Whether bf16 matrix products are native on ``device`` (a CUDA GPU with bf16, or :func:`cpu_has_native_bf16`)."""
    device = th.device(device)
    if device.type == "cuda":
        return th.cuda.is_available() and th.cuda.is_bf16_supported()
    if device.type == "cpu":
        return cpu_has_native_bf16()
    return False


def hardware_info() -> dict[str, Any]:
    """What results files record about the CPU: its model, PyTorch's vector capability and native bf16."""
    return {
        "cpu_model": cpu_model(),
        "cpu_capability": th.backends.cpu.get_cpu_capability(),
        "cpu_native_bf16": cpu_has_native_bf16(),
        "torch": th.__version__,
    }


def check_mixed_precision(setting: Any) -> bool | str:
    """Validate a ``mixed_precision`` argument (``False``, ``True`` or ``"auto"``)."""
    if setting == "auto" or isinstance(setting, bool):
        return setting
    raise ValueError(f"mixed_precision must be one of {MIXED_PRECISION_MODES}, got {setting!r}")


def use_bf16(setting: bool | str, device: th.device | str) -> bool:
    """Whether an update on ``device`` runs under bf16 autocast for ``mixed_precision=setting``.

    ``"auto"``: only where bf16 is native. ``True``: always, with a warning (once per call site) where
    it is not, since emulated bf16 is many times slower than fp32.
    """
    if setting == "auto":
        return native_bf16(device)
    if setting and not native_bf16(device):
        where = "this GPU" if th.device(device).type == "cuda" else f"this CPU ({cpu_model()}, no AMX or AVX-512 BF16)"
        warnings.warn(
            f"mixed_precision=True on {where}: bf16 is emulated here and slow ({EMULATED_BF16_SLOWDOWN} on "
            "AVX2-only CPUs). Use mixed_precision='auto' (bf16 only where it is native) or False.",
            stacklevel=3,
        )
    return bool(setting)
