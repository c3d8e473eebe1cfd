"""FK / skinning throughput of the body backends (frames/s), batch 32 x 120 frames.

    python benchmarks/bench_fk.py [--threads 1]

anny: the real game_engine rig (13,718 vertices, built into the BodyConfig cache dir).
smplx: a synthetic SMPL-H-sized model file (6,890 vertices, 52 joints, 10 betas, random buffers) in the
official pkl layout, since official files cannot ship; FK cost does not depend on the buffers' values.
"""

from __future__ import annotations

import argparse
import pickle
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def synthetic_smplh(path: Path, num_verts: int = 6890, num_betas: int = 10) -> None:
    from padhoi.body.constants import SMPL_PARENTS

    rng = np.random.default_rng(0)
    parents = list(SMPL_PARENTS[:22])
    for wrist, start in ((20, 22), (21, 37)):
        for f in range(5):
            parents += [wrist, start + 3 * f, start + 3 * f + 1]
    w = rng.random((num_verts, 52)) ** 8
    w /= w.sum(1, keepdims=True)
    jreg = rng.random((52, num_verts))
    jreg /= jreg.sum(1, keepdims=True)
    data = {
        "v_template": rng.normal(size=(num_verts, 3)),
        "shapedirs": rng.normal(size=(num_verts, 3, num_betas)) * 0.01,
        "posedirs": rng.normal(size=(num_verts, 3, 459)) * 1e-3,
        "J_regressor": jreg,
        "weights": w,
        "kintree_table": np.stack([np.array([4294967295] + parents[1:]), np.arange(52)]),
        "f": rng.integers(0, num_verts, size=(13776, 3)),
        "hands_componentsl": np.eye(45),
        "hands_componentsr": np.eye(45),
        "hands_meanl": np.zeros(45),
        "hands_meanr": np.zeros(45),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        pickle.dump(data, fh)


def timeit(fn, reps: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model
    from padhoi.geometry import rotations as rot

    tmp = Path(tempfile.mkdtemp())
    synthetic_smplh(tmp / "smplh" / "SMPLH_NEUTRAL.pkl")
    bodies = {
        "anny": load_body_model(BodyConfig()),
        "smplx": load_body_model(BodyConfig(backend="smplx", smplx_model_path=str(tmp), smplx_num_betas=10)),
    }
    b, t = 32, 120
    g = torch.Generator().manual_seed(0)
    trans = torch.randn(b, t, 3, generator=g)
    root = rot.axis_angle_to_matrix(torch.randn(b, t, 3, generator=g))
    local = rot.axis_angle_to_matrix(0.3 * torch.randn(b, t, 21, 3, generator=g))
    print(f"threads={args.threads}  batch={b}x{t}={b * t} frames")
    print(f"{'backend':8s} {'op':28s} {'ms/call':>10s} {'frames/s':>12s}")
    for name, body in bodies.items():
        betas = torch.zeros(b, 1, body.num_betas)
        rows = [
            ("fk (mean shape)", lambda: body.forward(trans, root, local), b * t),  # noqa: B023
            ("fk (per-sequence betas)", lambda: body.forward(trans, root, local, betas), b * t),  # noqa: B023
            ("skin 1x120 (mean shape)", lambda: body.skin(trans[0], root[0], local[0]), t),  # noqa: B023
        ]
        for op, fn, n in rows:
            with torch.no_grad():
                sec = timeit(fn, args.reps)
            print(f"{name:8s} {op:28s} {sec * 1e3:10.1f} {n / sec:12.0f}")


if __name__ == "__main__":
    main()
