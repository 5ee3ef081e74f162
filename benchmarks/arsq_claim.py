"""ARSQ's suboptimal-data claim, setting by setting: ARSQ against CQN and the other methods of every grid that
tests it, with the paper's ratio beside ours (issue 24).

The claim (Liu et al. 2025, Sec. 5.1): on D4RL, where the data are not expert, ARSQ reaches 1.62x CQN's score on
average, about 2x with the bottom 30% of the episodes, and is ahead by most on the mixtures (medium-replay,
medium-expert). This script runs nothing: it reads the summaries the grids write and puts them side by side:

- ``suboptimal_data.json``: Meta-World, sparse rewards, successful episodes as BC data (the first grid), with
  plain BC on the same episodes from ``suboptimal_data_bc_successes.json``;
- ``suboptimal_data_sparse_all.json``: the same with every episode as BC data;
- ``suboptimal_data_dense_all.json``: dense rewards, every episode as BC data, the paper's dense-reward settings;
- ``arsq_paper_protocol.json``: the paper's D4RL protocol on the locomotion datasets made here.

A summary not written yet is listed as missing. Each row is a quality (or dataset) at the end of its runs
(``final``): the mean over the (task, seed) pairs that every method of its grid finished, ARSQ / CQN (the paper's
kind of ratio), the paired ARSQ - CQN difference with its Student-t 95% interval, and the verdict: *ARSQ ahead*
or *CQN ahead* where the interval excludes 0, else *level* (fewer than two pairs: no verdict). ``best other`` is the
strongest of the grid's other methods (SAC, BC), with its paired differences from ARSQ and from CQN (the same
interval), so that a row also says whether either RL method beats plain BC. A second table says what each
protocol change did to each method (successes -> all episodes as BC data; sparse -> dense rewards): the paired
difference over the cells both Meta-World settings finished.

Usage (from the repository root)::

    python benchmarks/arsq_claim.py      # -> benchmarks/results/arsq_claim.{json,md}
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from sb3_c2f.benchmark import report

try:  # run as a script (python benchmarks/arsq_claim.py) or as a module (python -m benchmarks.arsq_claim)
    from _shared import signed
    from suboptimal_data import QUALITIES, _values, compare
except ImportError:
    from benchmarks._shared import signed
    from benchmarks.suboptimal_data import QUALITIES, _values, compare

RESULTS = Path(__file__).resolve().parent / "results"
#: The paper's ratios of ARSQ's mean score to CQN's (D4RL, its Sec. 5.1 and Fig. 5): over its nine datasets, and
#: with the bottom 30% of each dataset's episodes. The paper gives no per-dataset ratio in numbers (Fig. 4 only).
PAPER_RATIO = {"all": 1.62, "bottom30": 2.0}
#: (summary, setting, summary of further methods on the same data): the first grid predates plain BC as a method
#: of the grid, whose BC row is a grid of its own (``--algos bc --bc-data successes``).
META_WORLD = (
    ("suboptimal_data", "Meta-World, sparse rewards, successes as BC data", "suboptimal_data_bc_successes"),
    ("suboptimal_data_sparse_all", "Meta-World, sparse rewards, all episodes as BC data", None),
    ("suboptimal_data_dense_all", "Meta-World, dense rewards, all episodes as BC data, paper's settings", None),
)
LOCOMOTION = ("arsq_paper_protocol", "Locomotion (D4RL-style), the paper's protocol")
#: The protocol changes between the Meta-World settings (indices into META_WORLD: before, after) and what changed.
CHANGES = (
    (0, 1, "successes -> every episode as BC data (sparse rewards)"),
    (1, 2, "sparse -> dense rewards and the paper's dense-reward settings (every episode as BC data)"),
)


def _scaled(diff: dict[str, Any] | None, scale: float) -> dict[str, Any] | None:
    return None if diff is None else {"mean": scale * diff["mean"], "ci95": [scale * x for x in diff["ci95"]]}


def verdict(agg: dict[str, Any]) -> str:
    """``ARSQ ahead``, ``CQN ahead`` or ``level`` from the interval of the paired difference (``-``: none)."""
    diff = agg.get("arsq_minus_cqn")
    if agg.get("pairs", 0) < 2 or diff is None or not all(math.isfinite(x) for x in diff["ci95"]):
        return "-"
    low, high = diff["ci95"]
    return "ARSQ ahead" if low > 0 else "CQN ahead" if high < 0 else "level"


def paired(runs: list[dict[str, Any]], algos: list[str], a: str, b: str, scale: float) -> dict[str, Any] | None:
    """``a - b`` over the (task, seed) pairs that every method of ``algos`` finished, with its Student-t 95%
    interval (the pairs of :func:`compare`); None without two pairs."""
    values = {m: _values(runs, m, "final") for m in algos}
    keys = sorted(set.intersection(*(set(v) for v in values.values())))
    if len(keys) < 2:
        return None
    mean, low, high = report.mean_ci([values[a][k] - values[b][k] for k in keys])
    return _scaled({"mean": mean, "ci95": [low, high]}, scale)


def row(
    setting: str, part: str, agg: dict[str, Any], scale: float, paper: float | None, runs: list[dict[str, Any]]
) -> dict[str, Any]:
    """One line of the table from a grid's ``compare`` output and its runs (success rates: ``scale`` 100; scores:
    1): the strongest other method's paired differences from ARSQ and CQN too."""
    means = agg.get("mean") or {}
    others = {a: m for a, m in means.items() if a not in ("arsq", "cqn") and m is not None}
    best = max(others, key=lambda a: others[a]) if others else None
    diff = agg.get("arsq_minus_cqn")
    algos = [a for a, m in means.items() if m is not None]
    return {
        "setting": setting,
        "part": part,
        "pairs": agg.get("pairs", 0),
        "arsq": None if means.get("arsq") is None else scale * means["arsq"],
        "cqn": None if means.get("cqn") is None else scale * means["cqn"],
        "best_other": None
        if best is None
        else {
            "algo": best,
            "mean": scale * others[best],
            "minus": {rl: paired(runs, algos, best, rl, scale) for rl in ("arsq", "cqn") if rl in algos},
        },
        "arsq_over_cqn": agg.get("arsq_over_cqn"),
        "paper_ratio": paper,
        "arsq_minus_cqn": _scaled(diff, scale),
        "verdict": verdict(agg),
    }


def meta_world_grid(
    results: Path, name: str, extra: str | None, missing: list[str]
) -> tuple[list[dict[str, Any]], list[str], list[str]] | None:
    """A Meta-World grid's runs, methods and qualities from its summary (and ``extra``'s methods on the same
    data); None if not written. Appends the summaries not found to ``missing``."""
    path = results / f"{name}.json"
    if not path.exists():
        missing.append(name)
        return None
    summary = json.loads(path.read_text())
    runs, algos = list(summary["runs"]), list(summary["setting"]["algos"])
    if extra is not None and (results / f"{extra}.json").exists():
        more = json.loads((results / f"{extra}.json").read_text())
        runs += more["runs"]
        algos += [a for a in more["setting"]["algos"] if a not in algos]
    elif extra is not None:
        missing.append(extra)
    return runs, algos, list(summary["setting"]["qualities"])


def changes(results: Path) -> list[dict[str, Any]]:
    """What each protocol change did to each method: the paired ``after - before`` final success (percentage
    points) over the (quality, task, seed) cells both settings finished, with its Student-t 95% interval."""
    grids = [meta_world_grid(results, name, extra, []) for name, _, extra in META_WORLD]
    out: list[dict[str, Any]] = []
    for i, j, what in CHANGES:
        before, after = grids[i], grids[j]
        if before is None or after is None:
            continue
        for algo in [a for a in after[1] if a in before[1]]:
            b, a = ({(r["quality"], r["task"], r["seed"]): r["final"] for r in g[0]
                     if r["algo"] == algo and r["final"] is not None} for g in (before, after))  # fmt: skip
            keys = sorted(set(a) & set(b))
            if not keys:
                continue
            mean, low, high = report.mean_ci([a[k] - b[k] for k in keys])
            out.append({
                "change": what,
                "algo": algo,
                "pairs": len(keys),
                "before": 100 * sum(b[k] for k in keys) / len(keys),
                "after": 100 * sum(a[k] for k in keys) / len(keys),
                "diff": {"mean": 100 * mean, "ci95": [100 * low, 100 * high]} if len(keys) > 1 else None,
            })  # fmt: skip
    return out


def collect(results: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """The table's rows from the summaries found in ``results``, and the names of those not found."""
    rows: list[dict[str, Any]] = []
    missing: list[str] = []
    for name, setting, extra in META_WORLD:
        grid = meta_world_grid(results, name, extra, missing)
        if grid is None:
            continue
        runs, algos, qualities = grid
        for quality in qualities:
            mine = [r for r in runs if r["quality"] == quality]
            rows.append(row(setting, quality, compare(mine, algos, "final"), 100.0, None, mine))
        # the qualities pooled (a pair: quality, task and seed), the paper's kind of average; a grid summarised
        # before all three finished names the ones it pools
        pooled = [{**r, "task": f"{r['quality']}/{r['task']}"} for r in runs]
        part = "pooled" if set(qualities) == set(QUALITIES) else f"pooled ({', '.join(qualities)})"
        rows.append(row(setting, part, compare(pooled, algos, "final"), 100.0, PAPER_RATIO["all"], pooled))
    name, setting = LOCOMOTION
    path = results / f"{name}.json"
    if not path.exists():
        missing.append(name)
        return rows, missing
    summary = json.loads(path.read_text())
    for grid, agg in summary["grids"].items():  # normalised scores are in percent already
        rows.append(row(setting, grid, agg, 1.0, None, agg["rows"]))
    for pool, agg in summary.get("pooled", {}).items():
        members = [r for g, a in summary["grids"].items() if g.endswith("-bottom30") == (pool == "bottom30")
                   for r in a["rows"]]  # fmt: skip
        rows.append(row(setting, f"pooled ({pool})", agg, 1.0, PAPER_RATIO.get(pool), members))
    return rows, missing


def _num(x: float | None, unit: str = "") -> str:
    return "-" if x is None else f"{x:.0f}{unit}"


def _diff(d: dict[str, Any] | None) -> str:
    return "-" if d is None else f"{signed(d['mean'])} [{signed(d['ci95'][0])}, {signed(d['ci95'][1])}]"


def _ratio(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}x"


def markdown(rows: list[dict[str, Any]], missing: list[str], deltas: list[dict[str, Any]] | None = None) -> str:
    lines = [
        "# ARSQ's suboptimal-data claim, setting by setting",
        "",
        "Command: `python benchmarks/arsq_claim.py` (reads the grids' summaries, runs nothing). Final success (%) on",
        "Meta-World, final D4RL-normalised score on locomotion; means over the (task, seed) pairs every method of the",
        "grid finished; ARSQ - CQN paired, Student-t 95% interval; verdict where the interval excludes 0. The paper's",
        f"ratio: {PAPER_RATIO['all']}x over its nine D4RL datasets, {PAPER_RATIO['bottom30']}x with their bottom 30%",
        "(it gives none per dataset or for Meta-World).",
        "",
        "| setting | quality | pairs | ARSQ | CQN | best other | ARSQ / CQN | paper | ARSQ - CQN [95% CI] | verdict "
        "| best other - ARSQ; - CQN [95% CI] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        unit = "%" if r["setting"].startswith("Meta-World") else ""
        best = r["best_other"]
        diff = r["arsq_minus_cqn"]
        diff_text = "-" if r["pairs"] < 2 else _diff(diff)
        cells = [
            r["setting"],
            r["part"],
            str(r["pairs"]),
            _num(r["arsq"], unit),
            _num(r["cqn"], unit),
            "-" if best is None else f"{best['algo']} {_num(best['mean'], unit)}",
            _ratio(r["arsq_over_cqn"]),
            _ratio(r["paper_ratio"]),
            diff_text,
            r["verdict"],
            "-" if best is None else "; ".join(_diff(best["minus"].get(rl)) for rl in ("arsq", "cqn")),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    if deltas:
        lines += [
            "",
            "## What each protocol change did (Meta-World)",
            "",
            "Final success of each method before and after the change, over the (quality, task, seed) cells both",
            "settings finished; after - before paired, Student-t 95% interval, in percentage points.",
            "",
            "| change | method | cells | before | after | after - before [95% CI] |",
            "|---|---|---|---|---|---|",
        ]
        for d in deltas:
            cells = [d["change"], d["algo"], str(d["pairs"]), _num(d["before"], "%"), _num(d["after"], "%")]
            lines.append("| " + " | ".join([*cells, _diff(d["diff"])]) + " |")
    if missing:
        lines += ["", "Not written yet (their grids have not finished): " + ", ".join(f"`{m}.json`" for m in missing)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", default=str(RESULTS), help="folder of the summaries, and of the output")
    args = parser.parse_args(argv)
    results = Path(args.results)
    rows, missing = collect(results)
    deltas = changes(results)
    out = {"rows": rows, "changes": deltas, "missing": missing}
    (results / "arsq_claim.json").write_text(json.dumps(out, indent=1) + "\n")
    text = markdown(rows, missing, deltas)
    (results / "arsq_claim.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
