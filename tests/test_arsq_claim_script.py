"""benchmarks/arsq_claim.py: the claim's table from the grids' summaries (exact values, verdicts, missing grids)."""

import json

import pytest
from conftest import load_benchmark_script


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("arsq_claim")


def _runs(quality: str, finals: dict[str, list[float]]) -> list[dict]:
    """Summary rows of one seed per task and method (``finals[algo]``: each task's final success)."""
    return [
        {"quality": quality, "task": f"T{i}", "seed": 0, "algo": algo, "final": value}
        for algo, values in finals.items()
        for i, value in enumerate(values)
    ]


def test_table_pools_qualities_gives_verdicts_and_names_missing_grids(script, tmp_path):
    compare = script.compare
    runs = _runs("noisy", {"arsq": [0.5, 0.7, 0.6], "cqn": [0.2, 0.3, 0.25], "bc": [0.6, 0.1, 0.35]})
    runs += _runs("mixed", {"arsq": [0.1, 0.2, 0.15], "cqn": [0.4, 0.6, 0.5], "bc": [0.9, 0.9, 0.9]})
    algos = ["arsq", "cqn", "bc"]
    aggregate = {
        q: {"final": compare([r for r in runs if r["quality"] == q], algos, "final")} for q in ("noisy", "mixed")
    }
    summary = {"aggregate": aggregate, "runs": runs, "setting": {"algos": algos, "qualities": ["noisy", "mixed"]}}
    (tmp_path / "suboptimal_data_sparse_all.json").write_text(json.dumps(summary))
    assert script.main(["--results", str(tmp_path)]) == 0
    out = json.loads((tmp_path / "arsq_claim.json").read_text())
    rows = {r["part"]: r for r in out["rows"]}
    assert set(rows) == {"noisy", "mixed", "pooled (noisy, mixed)"}  # replay not summarised: named
    noisy, mixed, pooled = rows["noisy"], rows["mixed"], rows["pooled (noisy, mixed)"]
    # noisy: ARSQ +0.3, +0.4 and +0.35 over CQN, an interval above 0; mixed: the same below
    assert noisy["arsq"] == pytest.approx(60) and noisy["cqn"] == pytest.approx(25)
    assert noisy["verdict"] == "ARSQ ahead" and mixed["verdict"] == "CQN ahead"
    best = noisy["best_other"]
    assert (best["algo"], best["mean"]) == ("bc", pytest.approx(35))
    # BC - ARSQ: +0.1, -0.6, -0.25; BC - CQN: +0.4, -0.2, +0.1 (the same pairs)
    assert best["minus"]["arsq"]["mean"] == pytest.approx(-25) and best["minus"]["cqn"]["mean"] == pytest.approx(10)
    assert noisy["arsq_over_cqn"] == pytest.approx(0.6 / 0.25) and noisy["paper_ratio"] is None
    assert pooled["pairs"] == 6 and pooled["paper_ratio"] == 1.62
    assert pooled["arsq"] == pytest.approx(37.5) and pooled["cqn"] == pytest.approx(37.5)
    assert pooled["verdict"] == "level" and pooled["arsq_minus_cqn"]["mean"] == pytest.approx(0)
    assert out["missing"] == ["suboptimal_data", "suboptimal_data_dense_all", "arsq_paper_protocol"]
    text = (tmp_path / "arsq_claim.md").read_text()
    assert "| noisy | 3 | 60% | 25% | bc 35% | 2.40x | - | +35 [+23, +47] | ARSQ ahead |" in text
    assert "`suboptimal_data.json`, `suboptimal_data_dense_all.json`, `arsq_paper_protocol.json`" in text


def test_fewer_than_two_pairs_give_no_verdict(script):
    agg = script.compare(_runs("noisy", {"arsq": [1.0], "cqn": [0.0]}), ["arsq", "cqn"], "final")
    assert agg["pairs"] == 1 and script.verdict(agg) == "-"


def test_the_first_grid_takes_its_bc_row_from_the_bc_grid_of_the_same_data(script, tmp_path):
    rl = _runs("noisy", {"arsq": [0.5, 0.7, 0.6], "cqn": [0.2, 0.3, 0.25]})
    first = {"runs": rl, "setting": {"algos": ["arsq", "cqn"], "qualities": ["noisy"]}}
    bc = {"runs": _runs("noisy", {"bc": [0.9, 0.8, 1.0]}), "setting": {"algos": ["bc"], "qualities": ["noisy"]}}
    (tmp_path / "suboptimal_data.json").write_text(json.dumps(first))
    rows, missing = script.collect(tmp_path)
    assert rows[0]["best_other"] is None and "suboptimal_data_bc_successes" in missing
    (tmp_path / "suboptimal_data_bc_successes.json").write_text(json.dumps(bc))
    rows, missing = script.collect(tmp_path)
    best = rows[0]["best_other"]
    assert (best["algo"], best["mean"], rows[0]["pairs"]) == ("bc", pytest.approx(90), 3)
    assert best["minus"]["arsq"]["mean"] == pytest.approx(30) and best["minus"]["cqn"]["mean"] == pytest.approx(65)
    assert "suboptimal_data_bc_successes" not in missing


def test_protocol_changes_pair_each_method_over_the_cells_both_settings_finished(script, tmp_path):
    first = _runs("noisy", {"arsq": [0.5, 0.7, 0.6], "cqn": [0.2, 0.3, 0.25]})
    bc = _runs("noisy", {"bc": [0.9, 0.8, 1.0]})
    second = _runs("noisy", {"arsq": [0.4, 0.55, 0.45], "cqn": [0.2, 0.3], "bc": [0.5, 0.5, 0.5]})  # CQN: T2 unfinished
    for name, runs, algos in (
        ("suboptimal_data", first, ["arsq", "cqn"]),
        ("suboptimal_data_bc_successes", bc, ["bc"]),
        ("suboptimal_data_sparse_all", second, ["arsq", "cqn", "bc"]),
    ):
        (tmp_path / f"{name}.json").write_text(
            json.dumps({"runs": runs, "setting": {"algos": algos, "qualities": ["noisy"]}})
        )
    deltas = {d["algo"]: d for d in script.changes(tmp_path)}
    assert set(deltas) == {"arsq", "cqn", "bc"}  # no dense grid: one change only
    arsq, cqn, bc_delta = deltas["arsq"], deltas["cqn"], deltas["bc"]
    assert (arsq["pairs"], arsq["before"], arsq["after"]) == (3, pytest.approx(60), pytest.approx(140 / 3))
    assert arsq["diff"]["mean"] == pytest.approx(-40 / 3) and arsq["diff"]["ci95"][1] < 0  # -10, -15, -15
    assert cqn["pairs"] == 2 and cqn["diff"]["mean"] == pytest.approx(0)  # T0 and T1 only
    assert bc_delta["diff"]["mean"] == pytest.approx(-40)
    script.main(["--results", str(tmp_path)])
    assert (
        "| successes -> every episode as BC data (sparse rewards) | arsq | 3 | 60% | 47% | -13 ["
        in (tmp_path / "arsq_claim.md").read_text()
    )
