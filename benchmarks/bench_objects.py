"""Objects benchmarks: SDF queries/s (numpy, torch, torch+backward) for a box union and a grid SDF,
grid-SDF build time, and library build time at the smoke counts.

    python benchmarks/bench_objects.py [--points 100000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from padhoi.objects.configuration_objects import ObjectsConfig
from padhoi.objects.families import sample_procedural
from padhoi.objects.library import asset_from_mesh, build_library, load_mesh, omomo_largebox_path
from padhoi.objects.bps import make_bps_basis
from padhoi.objects.primitives import primitive_arrays
from padhoi.objects.sdf import BoxUnionSDF, GridSDF

SMOKE = {
    "boxes": {"count": 12},
    "tables": {"count": 6},
    "chairs": {"count": 12},
    "platforms": {"count": 6},
    "sdf_grid_resolution": 32,
    "bps_surface_samples": 10000,
}


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.6, 0.6, size=(args.points, 3))
    points_t = torch.tensor(points, dtype=torch.float32)

    chair = sample_procedural("chair", 0, ObjectsConfig(chairs={"armrest_probability": 1.0}))
    union = BoxUnionSDF.from_quats(*primitive_arrays(chair.primitives))
    t0 = time.perf_counter()
    grid = GridSDF.from_mesh(load_mesh(omomo_largebox_path()), resolution=64, padding=0.05)
    grid64_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    GridSDF.from_mesh(load_mesh(omomo_largebox_path()), resolution=32, padding=0.05)
    grid32_s = time.perf_counter() - t0

    def backward(sdf):
        p = points_t.clone().requires_grad_(True)
        sdf(p).sum().backward()

    rows = []
    for name, sdf in ((f"box union ({len(chair.primitives)} boxes)", union), ("grid 64^3 (OMOMO largebox)", grid)):
        for mode, fn in (
            ("numpy f64", lambda: sdf(points)),
            ("torch f32", lambda: sdf(points_t)),
            ("torch f32 + backward", lambda: backward(sdf)),
        ):
            fn()  # warm-up (torch constant caches)
            rows.append((name, mode, args.points / _best(fn, args.repeats)))

    t0 = time.perf_counter()
    library = build_library(ObjectsConfig.model_validate(SMOKE))
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    asset_from_mesh(omomo_largebox_path(), make_bps_basis(), grid_resolution=64)
    largebox_s = time.perf_counter() - t0

    print(f"SDF queries ({args.points} points, best of {args.repeats}, 1 torch thread)")
    print(f"{'sdf':32s} {'mode':22s} {'queries/s':>12s}")
    for name, mode, qps in rows:
        print(f"{name:32s} {mode:22s} {qps:12.3g}")
    print()
    print(f"{'build':48s} {'seconds':>8s}")
    print(f"{'grid SDF 32^3, OMOMO largebox (27k faces)':48s} {grid32_s:8.2f}")
    print(f"{'grid SDF 64^3, OMOMO largebox (27k faces)':48s} {grid64_s:8.2f}")
    print(f"{'asset_from_mesh largebox (64^3 grid + BPS)':48s} {largebox_s:8.2f}")
    print(f"{f'library, smoke counts ({len(library)} objects, grid 32^3)':48s} {build_s:8.2f}")


if __name__ == "__main__":
    main()
