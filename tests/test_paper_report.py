"""The paper report: every cell from the evaluations given, the paper's number beside it where known, bootstrap
intervals over windows, and cells without windows marked with the reason."""

from __future__ import annotations

import numpy as np

from padhoi.paper_report import NEEDS_OMOMO, PaperConfig, bootstrap_interval, report


def _evaluation(values: list[float]) -> dict:
    rows = [{"f1": v, "MPJPE": 10 * v, "P_hand": 0.1, "T_xy": 1.0, "FS": 0.5} for v in values]
    mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    results = {
        "seen": {"windows": len(rows), "C_F1": mean["f1"], **{k: v for k, v in mean.items() if k != "f1"}},
        "unseen": {"windows": 0},
        "unseen_sim": {"windows": 0},
    }
    return {"results": results, "per_window": {"seen": rows}}


def test_report_cells_intervals_paper_numbers_and_missing_cells():
    cfg = PaperConfig(bootstrap=500)
    evals = {"hybrid": _evaluation([0.2, 0.4, 0.6, 0.8]), "real_only": _evaluation([0.1, 0.3])}
    quality = {
        "reference": "held-out simulator rollouts",
        "table": {"Mapping+IK": {"C_F1": 0.5, "episodes": 2}},
    }
    md, data = report(evals, quality, {"profile": "toy"}, cfg)
    cell = data["cells"]["hybrid"]["seen"]["C_F1"]
    assert cell["mean"] == 0.5 and cell["paper"] == 0.69  # the paper's seen C_F1 beside ours
    lo, hi = cell["ci95"]
    assert 0.2 <= lo < 0.5 < hi <= 0.8
    assert data["cells"]["hybrid"]["unseen"]["missing"] == NEEDS_OMOMO
    assert "## Table 2 (real-only vs hybrid)" in md and "## Table 4 (retargeting)" in md
    assert "0.5 (paper 0.13)" in md  # Mapping+IK C_F1 beside the paper's
    assert "Table 3" not in md  # no coarse_only experiment run: no comparison invented


def test_bootstrap_interval_needs_two_values_and_covers_the_mean():
    assert bootstrap_interval([1.0], 100) is None and bootstrap_interval([1.0, 2.0], 0) is None
    lo, hi = bootstrap_interval(list(np.linspace(0, 1, 50)), 1000, seed=1)
    assert lo < 0.5 < hi and hi - lo < 0.3
    assert bootstrap_interval([1.0, float("nan"), 3.0], 100) is not None  # NaNs dropped
