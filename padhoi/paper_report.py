"""The paper's tables from measured runs: ``paper_report.md`` + ``paper_report.json`` (the ``paper`` flow).

An *experiment* is the pipeline run again with a few overrides (``PaperConfig.experiments``: e.g. real-only data,
Coarse-only shards, a substitution ratio); stages it does not change are reused from the store, so only shards →
diffusion → evaluate run per experiment. The report puts every cell beside the paper's number where the paper's
number is known here (``PAPER_NUMBERS``; "–" otherwise), with a bootstrap 95 % interval over the evaluated windows
(episodes for retargeting) and the window counts, and marks cells that need data this machine does not have
(OMOMO's unseen objects) instead of leaving them empty.

Tables: 2 = real-only vs hybrid (seen / unseen real objects / held-out sim objects); 3 = Coarse-only vs
Coarse+Refine data; 4 = retargeting (Mapping+IK / Coarse / Coarse+Refine on held-out simulator rollouts);
5 = substitution ratios.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import Field

from padhoi.configuration_base import StrictConfig

# name -> overrides of the base profile (section.field=value, as `--set`)
DEFAULT_EXPERIMENTS: dict[str, list[str]] = {
    "hybrid": [],
    "real_only": ["shards.include_sim=false"],
    "coarse_only": ["shards.sim_stage=retarget"],
    "substitute_30": ["shards.split.mix.mode=substitute", "shards.split.mix.sim_fraction=0.3"],
    "substitute_50": ["shards.split.mix.mode=substitute", "shards.split.mix.sim_fraction=0.5"],
    "substitute_80": ["shards.split.mix.mode=substitute", "shards.split.mix.sim_fraction=0.8"],
}
TABLES: dict[str, tuple[str, ...]] = {  # which experiments each table compares
    "Table 2 (real-only vs hybrid)": ("real_only", "hybrid"),
    "Table 3 (Coarse-only vs Coarse+Refine data)": ("coarse_only", "hybrid"),
    "Table 5 (substitution ratio)": ("real_only", "substitute_30", "substitute_50", "substitute_80"),
}
GROUPS = ("seen", "unseen", "unseen_sim")
METRICS = ("C_F1", "MPJPE", "P_hand", "T_xy", "FS")
PER_WINDOW_KEY = {"C_F1": "f1"}  # per_window.json names the contact scores by ContactScores fields
PAPER_NUMBERS: dict[
    tuple[str, str, str], float
] = {  # (experiment, group, metric) -> the paper's figure (docs/paper.md)
    ("hybrid", "unseen", "C_F1"): 0.68,
    ("hybrid", "unseen", "MPJPE"): 16.18,
    ("hybrid", "unseen", "P_hand"): 0.19,
    ("hybrid", "seen", "C_F1"): 0.69,
    ("hybrid", "seen", "MPJPE"): 14.97,
    ("retarget", "Coarse+Refine", "C_prec"): 0.72,
    ("retarget", "Coarse+Refine", "C_rec"): 0.99,
    ("retarget", "Coarse+Refine", "C_F1"): 0.83,
    ("retarget", "Coarse+Refine", "P_hand"): 0.02,
    ("retarget", "Mapping+IK", "C_F1"): 0.13,
}
NEEDS_OMOMO = "needs OMOMO (user download: unseen real objects)"


class PaperConfig(StrictConfig):
    """The ``paper`` flow: which experiments to run and how the report's intervals are drawn."""

    experiments: dict[str, list[str]] = Field(
        default_factory=lambda: dict(DEFAULT_EXPERIMENTS),
        description="experiment name -> overrides of the profile (section.field=value); 'hybrid' is the base run",
    )
    bootstrap: int = Field(1000, ge=0, description="bootstrap resamples for the 95 % intervals (0 = none)")
    seed: int = Field(0, description="bootstrap seed")


def bootstrap_interval(values: Sequence[float], resamples: int, seed: int = 0) -> tuple[float, float] | None:
    """95 % percentile interval of the mean of ``values`` (NaNs dropped); None with fewer than 2 values."""
    v = np.asarray([x for x in values if x is not None and not math.isnan(x)], np.float64)
    if len(v) < 2 or resamples <= 0:
        return None
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, len(v), (resamples, len(v)))].mean(1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def _cell(mean: float | None, ci: tuple[float, float] | None, paper: float | None) -> str:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "–"
    text = f"{mean:.3g}" + (f" [{ci[0]:.3g}, {ci[1]:.3g}]" if ci else "")
    return text + (f" (paper {paper:g})" if paper is not None else "")


def report(
    evaluations: Mapping[str, Mapping[str, Any]],
    retarget_quality: Mapping[str, Any] | None,
    setup: Mapping[str, Any],
    cfg: PaperConfig,
) -> tuple[str, dict[str, Any]]:
    """``evaluations``: experiment -> {"results": results.json, "per_window": per_window.json} of its evaluate
    artifact; ``retarget_quality``: retarget_quality.json; ``setup``: profile, data sizes, seeds (printed as given).
    Returns the markdown and the JSON (every cell: mean, interval, windows, the paper's number)."""
    cells: dict[str, Any] = {}
    lines = ["# padhoi: the paper's tables, measured", ""]
    lines += [f"- **{k}**: {v}" for k, v in setup.items()]
    lines += ["", "Cells: mean [bootstrap 95 % interval over windows] (paper's number where known here).", ""]
    for title, names in TABLES.items():
        present = [n for n in names if n in evaluations]
        if len(present) < 2:  # a table compares experiments: with one of them run it would compare nothing
            continue
        lines += [f"## {title}", "", "| experiment | objects | windows | " + " | ".join(METRICS) + " |"]
        lines.append("|---|---|---:|" + "---|" * len(METRICS))
        for name in present:
            res, per_window = evaluations[name]["results"], evaluations[name].get("per_window", {})
            for group in GROUPS:
                agg = res.get(group, {})
                n = int(agg.get("windows", 0))
                row = cells.setdefault(name, {}).setdefault(group, {"windows": n})
                if n == 0:
                    why = NEEDS_OMOMO if group == "unseen" else "no windows in this profile"
                    lines.append(
                        f"| {name} | {group} | 0 | " + " | ".join([why] + ["–"] * (len(METRICS) - 1)) + " |"
                    )
                    row["missing"] = why
                    continue
                out = []
                for m in METRICS:
                    values = [w.get(PER_WINDOW_KEY.get(m, m)) for w in per_window.get(group, [])]
                    ci = bootstrap_interval(values, cfg.bootstrap, cfg.seed)
                    paper = PAPER_NUMBERS.get((name, group, m))
                    row[m] = {"mean": agg.get(m), "ci95": ci, "paper": paper}
                    out.append(_cell(agg.get(m), ci, paper))
                lines.append(f"| {name} | {group} | {n} | " + " | ".join(out) + " |")
        lines.append("")
    if retarget_quality is not None:
        table = retarget_quality.get("table", {})
        cols = ("C_prec", "C_rec", "C_F1", "C_%", "P_hand")
        lines += ["## Table 4 (retargeting)", "", f"Reference: {retarget_quality.get('reference', '?')}.", ""]
        lines += ["| variant | episodes | " + " | ".join(cols) + " |", "|---|---:|" + "---|" * len(cols)]
        for variant, row in table.items():
            vals = [_cell(row.get(c), None, PAPER_NUMBERS.get(("retarget", variant, c))) for c in cols]
            lines.append(f"| {variant} | {row.get('episodes', '?')} | " + " | ".join(vals) + " |")
            cells.setdefault("retarget", {})[variant] = {
                c: {"mean": row.get(c), "paper": PAPER_NUMBERS.get(("retarget", variant, c))} for c in cols
            }
        lines.append("")
    return "\n".join(lines), {"setup": dict(setup), "cells": cells, "experiments": cfg.experiments}


def write_report(folder, markdown: str, data: Mapping[str, Any]) -> None:
    """``paper_report.md`` and ``paper_report.json`` into ``folder`` (created)."""
    from pathlib import Path

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    (out / "paper_report.md").write_text(markdown)
    (out / "paper_report.json").write_text(json.dumps(data, indent=2, default=float))
