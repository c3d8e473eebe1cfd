"""Which strict-sit condition fails? Over every frame with the pelvis over the seat: pelvis height, upright torso,
both feet down, and all four (the strict condition of ``padhoi.sim.tasks.sit``), for back-to-chair and paper starts.

    python benchmarks/diag_sit_strict.py FOLDER --objects .padhoi/artifacts/objects/<key> [--envs 16] [--seed 7]

FOLDER: a shipped expert or a training checkpoint (copied and exported, never written).
"""

from __future__ import annotations

import argparse

import numpy as np

from padhoi.rl.training_checkpoint import policy_from_folder
from padhoi.sim.configuration_sim import default_task_config
from padhoi.sim.vec_env import BatchedHOISim

SCENES = {
    "back": dict(
        start_distance=(0.5, 1.0), start_arc_deg=30.0, back_to_object_prob=1.0, start_yaw_jitter_deg=30.0
    ),
    "paper": {},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("--objects", required=True)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    pol = policy_from_folder(a.folder)
    for name, scene in SCENES.items():
        tc = default_task_config("sit", **scene)
        sim = BatchedHOISim("sit", a.envs, objects=a.objects, task_config=tc, seed=a.seed)
        task = sim.task
        obs = sim.reset()
        cnt = dict.fromkeys(("over", "height", "upright", "feet", "all"), 0)
        for _ in range(tc.episode_frames):
            obs, *_ = sim.step(pol.act(obs, deterministic=True))
            part = task.strict_parts(sim.gather(refresh=False), sim.context())
            over, height, up, feet = part["over"], part["height"], part["upright"], part["feet"]
            cnt["over"] += int(over.sum())
            cnt["height"] += int((over & height).sum())
            cnt["upright"] += int((over & up).sum())
            cnt["feet"] += int((over & feet).sum())
            cnt["all"] += int((over & height & up & feet).sum())
        n = max(cnt["over"], 1)
        frac = {k: f"{cnt[k] / n:.0%}" for k in ("height", "upright", "feet", "all")}
        print(f"{name}: {cnt['over']} frames over the seat ({a.envs} episodes); of them {frac}")
        sim.close()


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
