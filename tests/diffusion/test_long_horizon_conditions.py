"""Issue 8: which frames each long-horizon window conditions (``condition_window_end``) and where the windows
start (``boundaries``) — the mask layout handed to the sampler, checked frame by frame."""

import numpy as np
import pytest
from diffusion_fixtures import stand_in_denoiser_config

from padhoi.dataset.features import FEATURE_DIM, OBJ_XY, OBJ_XYZ
from padhoi.diffusion.configuration_diffusion import SamplingConfig
from padhoi.diffusion.long_horizon import (
    LongHorizonPlan,
    conditioned_frames,
    generate_long_horizon,
    plan_window_starts,
)

W, O, N = 120, 10, 330  # noqa: E741 -- window, overlap, frames (the bench plan's notation)
WAYPOINTS = (110, 219)  # the bench plan: 4 waypoints spread over 330 frames


class RecordingSampler:
    """Stands in for HOISampler: records each window's mask and returns the known entries."""

    def __init__(self) -> None:
        self.cfg = stand_in_denoiser_config(W)
        self.masks: list[np.ndarray] = []

    def sample(self, known, mask, bps, text, lengths, **kw):
        self.masks.append(mask[0].copy())
        return np.where(mask, known, 0.0).astype(np.float32)


def make_plan() -> LongHorizonPlan:
    start = np.zeros(FEATURE_DIM, np.float32)
    start[84:216] = np.tile([1, 0, 0, 0, 1, 0], 22)
    return LongHorizonPlan(
        frames=N,
        start_frame=start,
        waypoint_frames=np.array(WAYPOINTS),
        waypoint_xy=np.array([[1.5, 0.0], [2.5, 0.5]]),
        final_object_xyz=np.array([3.5, 0.5, 0.2]),
        texts=["a"],
        bps=np.zeros((4, 3)),
    )


def layout(cwe: str, boundaries: str) -> tuple[list[int], list[dict[str, list[int]]]]:
    """Window starts and, per window, the absolute frames with full state / object xy only / object xyz."""
    sampler = RecordingSampler()
    res = generate_long_horizon(
        sampler,
        lambda p: np.zeros((len(p), 384), np.float32),
        make_plan(),
        overlap=O,
        steps=1,
        condition_window_end=cwe,
        boundaries=boundaries,
    )
    out = []
    for s, m in zip(res.starts, sampler.masks, strict=False):
        full = np.nonzero(m[:, :FEATURE_DIM].all(1))[0]
        xyz = np.nonzero(m[:, OBJ_XYZ].all(1) & ~m[:, :FEATURE_DIM].all(1))[0]
        xy = np.nonzero(m[:, OBJ_XY].all(1) & ~m[:, OBJ_XYZ].all(1))[0]
        assert m.sum() == len(full) * FEATURE_DIM + 3 * len(xyz) + 2 * len(xy)  # nothing else is conditioned
        out.append({"full": (s + full).tolist(), "xy": (s + xy).tolist(), "xyz": (s + xyz).tolist()})
    return res.starts, out


def test_fixed_all_is_the_chois_layout():
    starts, win = layout("all", "fixed")
    assert starts == [0, 110, 220]
    assert win[0] == {"full": [0], "xy": [29, 59, 89, 110, 119], "xyz": []}
    assert win[1] == {"full": list(range(110, 120)), "xy": [139, 169, 199, 219, 229], "xyz": []}
    assert win[2] == {"full": list(range(220, 230)), "xy": [249, 279, 309], "xyz": [329]}
    # the flaw: overlap frames 110 and 119 / 229 were conditioned (spiked) frames of the previous window
    assert {110, 119} <= set(conditioned_frames(make_plan(), 0, W, 1, "all"))


def test_final_only_drops_the_non_final_window_ends():
    starts, win = layout("final_only", "fixed")
    assert starts == [0, 110, 220]
    assert win[0]["xy"] == [29, 59, 89, 110] and win[1]["xy"] == [139, 169, 199, 219]
    assert win[2] == {"full": list(range(220, 230)), "xy": [249, 279, 309], "xyz": [329]}


@pytest.mark.parametrize("cwe", ["all", "final_only"])
def test_avoid_conditions_keeps_conditioned_frames_out_of_the_overlaps(cwe):
    starts, win = layout(cwe, "avoid_conditions")
    assert starts == [
        0,
        100,
        209,
        220,
    ]  # 110 → 100 (waypoint 110), 210 → 209 (waypoint 219); last window full
    assert starts == plan_window_starts(make_plan(), W, O, "avoid_conditions", cwe)
    for k in range(len(starts) - 1):
        overlap = set(range(starts[k + 1], starts[k + 1] + O))
        assert win[k + 1]["full"] == sorted(overlap)
        assert not overlap & set(win[k]["xy"] + win[k]["xyz"]), (
            f"window {k + 1}'s overlap holds a conditioned frame"
        )
    assert win[1]["xy"][0] == 110  # the waypoint moved out of the overlap is conditioned by the next window
    assert win[-1]["xyz"] == [N - 1] and all(max(w["xy"]) < N - 1 for w in win)
    covered = set().union(*(range(s, min(s + W, N)) for s in starts))
    assert covered == set(range(N))


def test_defaults_and_rejections():
    sc = SamplingConfig()
    assert (sc.condition_window_end, sc.window_boundaries) == ("final_only", "fixed")
    with pytest.raises(ValueError):
        SamplingConfig(window_boundaries="shifted")
    with pytest.raises(ValueError, match="boundaries"):
        plan_window_starts(make_plan(), W, O, "shifted")
    with pytest.raises(ValueError, match="condition_window_end"):
        layout("none", "fixed")
