"""``mixed_precision``: bf16 autocast only where bf16 is native ("auto"), a warning where it is forced."""

import warnings

import pytest
import torch as th

import c2f_envs.toy as toy
from sb3_c2f import CQN
from sb3_c2f.common import precision


@pytest.mark.parametrize("native", [False, True])
def test_auto_uses_bf16_only_where_it_is_native(monkeypatch, native):
    monkeypatch.setattr(precision, "cpu_has_native_bf16", lambda: native)
    assert precision.use_bf16("auto", "cpu") is native
    assert precision.use_bf16(False, "cpu") is False


def test_forcing_bf16_on_a_cpu_without_native_bf16_warns_with_the_slowdown(monkeypatch):
    monkeypatch.setattr(precision, "cpu_has_native_bf16", lambda: False)
    with pytest.warns(UserWarning, match=r"emulated.*8-24x its fp32 time.*mixed_precision='auto'"):
        assert precision.use_bf16(True, "cpu") is True
    monkeypatch.setattr(precision, "cpu_has_native_bf16", lambda: True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert precision.use_bf16(True, "cpu") is True


def test_mixed_precision_rejects_other_values():
    with pytest.raises(ValueError, match="mixed_precision must be one of"):
        CQN("MlpPolicy", toy.PRECISION_ID, mixed_precision="bf16")
    assert CQN("MlpPolicy", toy.PRECISION_ID, mixed_precision="auto").mixed_precision == "auto"


@pytest.mark.parametrize("native", [False, True])
def test_auto_model_update_runs_in_the_precision_the_hardware_allows(monkeypatch, native):
    monkeypatch.setattr(precision, "cpu_has_native_bf16", lambda: native)
    model = CQN(
        "MlpPolicy",
        toy.PRECISION_ID,
        demonstrations=toy.precision_demos(4),
        mixed_precision="auto",
        batch_size=4,
        demo_batch_size=4,
        policy_kwargs={"net_arch": [8]},
    )
    with model._autocast():
        out = th.nn.functional.linear(th.ones(2, 3), th.ones(4, 3))
    assert out.dtype == (th.bfloat16 if native else th.float32)
    model.pretrain(1)  # the update runs either way


def test_hardware_info_names_the_cpu_and_its_capability():
    info = precision.hardware_info()
    assert info["cpu_model"] and info["cpu_capability"] == th.backends.cpu.get_cpu_capability()
    assert isinstance(info["cpu_native_bf16"], bool)
