"""Objects benchmarks: SDF queries/s (numpy, torch, torch+backward) for a box union and a grid SDF,
grid-SDF build time, and library build time at the smoke counts. The grid's torch query
(one ``grid_sample``) is timed side by side with the former per-corner gather/trilinear code
(``reference_grid_query``, kept here as the reference) and checked against it.

    python benchmarks/bench_objects.py [--points 100000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from padhoi.objects.bps import make_bps_basis
from padhoi.objects.configuration_objects import ObjectsConfig
from padhoi.objects.families import sample_procedural
from padhoi.objects.library import asset_from_mesh, build_library, load_mesh, omomo_largebox_path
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


def reference_grid_query(grid: GridSDF, points: torch.Tensor) -> torch.Tensor:
    """The former torch path of ``GridSDF.__call__``: 8 gathers + trilinear weights, outside the grid
    ``distance to the grid box + value at the clamped point``. points (..., 3) m -> (...) m."""
    values, origin, spacing = (
        torch.as_tensor(a, dtype=points.dtype) for a in (grid.values, grid.origin, grid.spacing)
    )
    shape = grid.shape
    top = torch.as_tensor(np.asarray(shape, dtype=np.float64) - 1.0, dtype=points.dtype)
    g = (points - origin) / spacing
    gc = torch.minimum(torch.maximum(g, torch.zeros_like(g)), top)
    i0 = torch.minimum(gc.floor(), top - 1).long()
    t = gc - i0.to(points.dtype)
    d = (g - gc) * spacing
    sq = (d * d).sum(-1)
    positive = sq > 0
    outside = torch.where(
        positive, torch.sqrt(torch.where(positive, sq, torch.ones_like(sq))), torch.zeros_like(sq)
    )
    flat = values.reshape(-1)
    sy, sz = shape[1] * shape[2], shape[2]
    base = i0[..., 0] * sy + i0[..., 1] * sz + i0[..., 2]
    tx, ty, tz = t[..., 0], t[..., 1], t[..., 2]
    result = 0.0
    for dx in (0, 1):
        wx = tx if dx else 1 - tx
        for dy in (0, 1):
            wy = ty if dy else 1 - ty
            for dz in (0, 1):
                wz = tz if dz else 1 - tz
                result = result + wx * wy * wz * flat[base + (dx * sy + dy * sz + dz)]
    return result + outside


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

    # grid_sample path vs the former gather path: values and gradients, points inside and outside the grid
    # (f64: in f32 a point within rounding of a cell face may land in the neighbouring cell, where the
    # piecewise-constant trilinear gradient jumps -- ~1 point in 1e5, equally valid either way)
    check = rng.uniform(grid.origin - 0.2, grid.upper + 0.2, size=(args.points, 3))
    diffs = {}
    for dtype in (torch.float32, torch.float64):
        out = []
        for query in (grid, lambda p: reference_grid_query(grid, p)):
            p = torch.tensor(check, dtype=dtype, requires_grad=True)
            v = query(p)
            v.sum().backward()
            out.append((v.detach(), p.grad))
        diffs[dtype] = (
            float((out[0][0] - out[1][0]).abs().max()),
            float((out[0][1] - out[1][1]).abs().max()),
        )

    rows = []
    reference = lambda p: reference_grid_query(grid, p)  # noqa: E731
    for name, sdf in (
        (f"box union ({len(chair.primitives)} boxes)", union),
        ("grid 64^3 (OMOMO largebox)", grid),
        ("grid 64^3, former gather path", reference),
    ):
        for mode, fn in (
            *((("numpy f64", lambda: sdf(points)),) if sdf is not reference else ()),  # noqa: B023
            ("torch f32", lambda: sdf(points_t)),  # noqa: B023
            ("torch f32 + backward", lambda: backward(sdf)),  # noqa: B023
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
    print(
        f"grid_sample vs former gather path ({args.points} points in/outside the grid): max |phi diff| "
        f"f32 {diffs[torch.float32][0]:.1e} m, f64 {diffs[torch.float64][0]:.1e} m; max |grad diff| "
        f"f64 {diffs[torch.float64][1]:.1e} (f32 {diffs[torch.float32][1]:.1e}: cell-face rounding)"
    )
    print()
    print(f"{'build':48s} {'seconds':>8s}")
    print(f"{'grid SDF 32^3, OMOMO largebox (27k faces)':48s} {grid32_s:8.2f}")
    print(f"{'grid SDF 64^3, OMOMO largebox (27k faces)':48s} {grid64_s:8.2f}")
    print(f"{'asset_from_mesh largebox (64^3 grid + BPS)':48s} {largebox_s:8.2f}")
    print(f"{f'library, smoke counts ({len(library)} objects, grid 32^3)':48s} {build_s:8.2f}")


if __name__ == "__main__":
    main()
