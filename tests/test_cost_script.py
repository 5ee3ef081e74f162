"""benchmarks/cost.py (training cost, GPU-ready) runs on a CPU at tiny shapes and writes its files."""

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from conftest import load_benchmark_script


@pytest.mark.slow  # the whole script (every section, a profile, a throughput run): an end-to-end job
def test_cost_script_measures_every_section_on_cpu(tmp_path):
    cost = load_benchmark_script("cost")
    results = cost.main(["--quick", "--device", "cpu", "--bf16", "on", "--out", str(tmp_path)])
    update = results["update"]
    for key in ("pixel_cqn", "state_cqn", "state_arsq"):
        assert update["median_ms"][f"{key}/fp32"] > 0 and update["median_ms"][f"{key}/bf16"] > 0
        assert update["gflop_per_update"][key] > 0
    assert update["ratios"]["state_cqn_over_sac"] == pytest.approx(
        update["median_ms"]["state_cqn/fp32"] / update["median_ms"]["state_sac/fp32"]
    )
    assert set(results["act"]["ratios_arsq_over_cqn"]) == {
        "state_stochastic", "state_deterministic", "pixel_stochastic", "pixel_deterministic"
    }  # fmt: skip
    assert set(results["throughput"]["steps_per_second"]) == {"cqn", "arsq", "sac"}
    assert all(v > 0 for v in results["throughput"]["steps_per_second"].values())
    for key in ("pixel_cqn/fp32", "pixel_cqn/bf16", "state_cqn/fp32", "state_cqn/bf16"):
        kinds = results["profile"][key]["ms_by_kind"]
        assert kinds["convolution" if key.startswith("pixel") else "matmul"] > 0
    assert all(v > 0 for v in results["limits"].values())
    floor = results["floor"]  # FLOPs at the limits: gflop / (GFLOP/s) in ms
    assert floor["floor_ms"]["state_cqn/fp32"] == pytest.approx(
        1000 * update["gflop_per_update"]["state_cqn"] / results["limits"]["matmul_64_float32_gflops"]
    )
    assert floor["floor_ms"]["pixel_cqn/bf16"] == pytest.approx(
        1000 * update["gflop_per_update"]["pixel_cqn"] / results["limits"]["encoder_convs_bfloat16_gflops"]
    )
    assert "state_sac/bf16" not in floor["floor_ms"]
    written = json.loads((tmp_path / "cost_cpu.json").read_text())
    assert written["meta"]["args"]["batch"] == 8
    text = (tmp_path / "cost_cpu.md").read_text()
    assert "## ms per gradient update" in text and "| pixel_cqn |" in text and "## Floor" in text


def test_cost_script_leaves_bf16_out_where_it_is_not_native_and_records_the_cpu(tmp_path, monkeypatch):
    cost = load_benchmark_script("cost")
    monkeypatch.setattr(cost, "native_bf16", lambda device: False)  # as on an AVX2-only CPU
    results = cost.main(["--quick", "--device", "cpu", "--sections", "limits", "update", "--out", str(tmp_path)])
    assert not any("bf16" in key for key in results["update"]["median_ms"])
    assert not any("bfloat16" in key for key in results["limits"])
    assert set(results["floor"]["state_cqn_floor_over_measured_sac"]) == {"fp32"}
    hardware = results["meta"]["hardware"]
    assert hardware["cpu_capability"] == cost.th.backends.cpu.get_cpu_capability() and hardware["cpu_model"]
    assert results["meta"]["bf16_measured"] is False
    assert "native bf16" in (tmp_path / "cost_cpu.md").read_text()


def test_cost_script_refuses_cuda_without_a_device(tmp_path, monkeypatch):
    cost = load_benchmark_script("cost")
    monkeypatch.setattr(cost.th.cuda, "is_available", lambda: False)  # as on a machine without a GPU
    with pytest.raises(SystemExit, match="no CUDA device"):
        cost.main(["--quick", "--device", "cuda", "--out", str(tmp_path)])


def test_update_levers_script_times_the_fused_step_against_the_shipped_one(tmp_path):
    """benchmarks/update_levers.py (issue 29): same loss on the same batch, every variant and part timed."""
    levers = load_benchmark_script("update_levers")
    results = levers.main(["--quick", "--out", str(tmp_path)])
    assert set(results["update_ms"]) == {"eager", "fused_adamw"}
    assert results["first_loss"]["fused_adamw"] == pytest.approx(results["first_loss"]["eager"], rel=1e-4)
    assert all(v > 0 for v in results["parts_ms"].values())
    assert (tmp_path / "update_levers.md").read_text().startswith("# Issue 29's levers")
