"""D_sim selection: by default a failed or fallen rollout is marked not kept by the rollouts stage and never read by
retarget (so it never reaches refine or the shards); a cap thins every task instead of dropping one."""

from __future__ import annotations

import json

import numpy as np

from padhoi.retarget.stage import balanced_cap, kept_episodes
from padhoi.rl.configuration_rl import RolloutsConfig
from padhoi.rl.stage import keep_reasons
from padhoi.sim.episode import EpisodeRecord, write_episodes

FRAMES = 40
# (task, success, strict success, fell)
OUTCOMES = [
    ("carry", True, True, False),
    ("carry", False, False, True),
    ("sit", True, False, False),
    ("sit", False, False, False),
    ("sit", True, True, False),
    ("climb", True, False, True),
    ("climb", True, True, False),
    ("climb", True, True, False),
]


def _rollouts(tmp_path, cfg: RolloutsConfig):
    """A rollouts-shaped folder marked the way the rollouts stage marks it (figures["kept"], episodes.json)."""
    episodes, rows = [], []
    z = np.zeros((FRAMES, 15, 3))
    quat = np.tile([1.0, 0, 0, 0], (FRAMES, 15, 1))
    for i, (task, success, strict, fell) in enumerate(OUTCOMES):
        reasons = keep_reasons(cfg, success, fell, FRAMES, strict)
        episodes.append(
            EpisodeRecord(
                z,
                quat,
                z,
                z,
                np.zeros((FRAMES, 28)),
                np.zeros((FRAMES, 3)),
                np.tile([1.0, 0, 0, 0], (FRAMES, 1)),
                np.zeros((FRAMES, 2), bool),
                task=task,
                object_id="box",
                success=success,
                fell=fell,
                seed=i,
                figures={"kept": float(not reasons), "strict_success": float(strict)},
            )
        )
        rows.append({"task": task, "kept": not reasons, "reasons": reasons})
    folder = tmp_path / "rollouts"
    write_episodes(folder, episodes, episodes_per_chunk=len(episodes))
    (folder / "episodes.json").write_text(json.dumps(rows))
    return folder


def test_by_default_failed_and_fallen_episodes_never_reach_retarget(tmp_path):
    cfg = RolloutsConfig()
    assert cfg.drop_falls and cfg.drop_failures and cfg.keep_success == "any_frame"
    chosen, figures = kept_episodes(_rollouts(tmp_path, cfg), None)
    picked = [i for i, _ in chosen]
    assert picked == [0, 2, 4, 6, 7]  # every one a success that did not fall
    assert all(ep.success and not ep.fell for _, ep in chosen)
    assert figures["rollout_episodes"] == 8 and figures["dropped_by_filter"] == 3
    assert figures["dropped_reasons"] == {"fell": 2, "failed": 2, "short": 0}  # an episode may have both
    assert figures["episodes_per_task"] == {"carry": 1, "climb": 2, "sit": 2}


def test_strict_keep_and_no_filter(tmp_path):
    strict = RolloutsConfig(keep_success="strict")
    chosen, figures = kept_episodes(_rollouts(tmp_path / "strict", strict), None)
    assert [i for i, _ in chosen] == [0, 4, 6, 7] and figures["dropped_reasons"]["failed"] == 4
    everything = RolloutsConfig(drop_falls=False, drop_failures=False)
    chosen, figures = kept_episodes(_rollouts(tmp_path / "all", everything), None)
    assert len(chosen) == 8 and figures["dropped_by_filter"] == 0


def test_a_cap_samples_across_tasks(tmp_path):
    chosen, figures = kept_episodes(_rollouts(tmp_path, RolloutsConfig()), 3)
    assert [ep.task for _, ep in chosen] == ["carry", "sit", "climb"]  # not the first three (carry, sit, sit)
    assert figures["left_out_by_cap"] == 2
    items = ["a1", "a2", "a3", "a4", "b1", "c1", "c2"]
    assert balanced_cap(items, lambda x: x[0], 5) == ["a1", "a2", "b1", "c1", "c2"]  # in the original order
    assert balanced_cap(items, lambda x: x[0], None) == items
    assert balanced_cap(items, lambda x: x[0], 99) == items


def test_a_cap_keeps_a_tasks_unseen_object_episodes():
    items = ["a1s", "a2s", "a3u", "b1s", "c1s", "c2u"]  # task letter, index, object split (s)een / (u)nseen
    split = lambda x: x[-1]  # noqa: E731
    assert balanced_cap(items, lambda x: x[0], 4) == [
        "a1s",
        "a2s",
        "b1s",
        "c1s",
    ]  # without groups: the first ones
    assert balanced_cap(items, lambda x: x[0], 4, split) == [
        "a1s",
        "a3u",
        "b1s",
        "c1s",
    ]  # a's unseen one kept
    assert balanced_cap(items, lambda x: x[0], 5, split) == ["a1s", "a3u", "b1s", "c1s", "c2u"]
