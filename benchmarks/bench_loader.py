"""Loader throughput vs a raw numpy slice and vs the diffusion training step; store size.

Builds a synthetic dataset (``--episodes`` episodes of ``--frames`` frames, random but
well-formed records) with the real ``build_dataset`` path, then measures side by side in one run:

1. ``HOIWindowDataset[i]`` (cut + canonicalise + pad + masks + BPS) windows/s, single process
2. the same through ``DataLoader(batch_size=32)`` (adds collation), windows/s
3. a raw numpy slice ``frames[a:a+120]`` of the same preloaded feature array, windows/s (ratio)
4. per-window Zarr slicing (``zarr_array[a:a+120]`` for each of the 6 arrays) vs the block-cached
   ``EpisodeStoreReader.read_frames`` — why we read whole blocks
5. training-step consumption: forward+backward of a transformer denoiser (batch 32, 120 frames)
   at smoke size (d=128, 2 layers) and paper size (d=512, 4 layers, ff 1024) → windows/s consumed
6. store bytes per 1,000 frames

Run: ``python benchmarks/bench_loader.py`` (≈1–2 min on 2 busy cores; ``--threads`` sets torch threads).
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from padhoi.dataset.build import build_dataset
from padhoi.dataset.configuration_dataset import ShardsConfig
from padhoi.dataset.loader import HOIWindowDataset, make_loader
from padhoi.dataset.store import HOIDataStore
from padhoi.geometry.rotations import axis_angle_to_quat, yaw_quat


def synthetic_records(n: int, frames: int, objects: list[str], seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = np.arange(frames) / 30.0
        root = np.stack([rng.normal() + 0.5 * t, rng.normal() + 0.2 * t, 0.9 + 0.02 * np.sin(t)], -1)
        yaw = rng.uniform(-np.pi, np.pi) + 0.3 * np.sin(t)
        out.append(
            {
                "name": f"ep{i:05d}",
                "fps": 30.0,
                "skeleton": "smpl22",
                "root_trans": root,
                "root_rot": yaw_quat(yaw),
                "local_rot": axis_angle_to_quat(0.2 * rng.normal(size=(frames, 21, 3))),
                "joints": root[:, None] + 0.3 * rng.normal(size=(frames, 24, 3)),
                "obj_id": objects[i % len(objects)],
                "obj_trans": root + [0.4, 0.0, -0.3],
                "obj_rot": yaw_quat(0.5 * yaw),
                "contacts": rng.random((frames, 2)) > 0.5,
                "text": ["A person picks up a box.", "A person sits on a chair."][i % 2],
                "task": ["carry", "sit"][i % 2],
                "source": "sim" if i % 3 else "real",
                "meta": {},
            }
        )
    return out


def write_objects(d: Path, ids: list[str]) -> None:
    d.mkdir(parents=True)
    (d / "catalog.json").write_text(
        json.dumps([{"object_id": o, "family": "box", "split": "seen"} for o in ids])
    )
    np.save(d / "bps.npy", np.random.default_rng(0).normal(size=(len(ids), 1024, 3)).astype(np.float32))


def rate(fn, n: int) -> float:
    t = time.perf_counter()
    for i in range(n):
        fn(i)
    return n / (time.perf_counter() - t)


def train_step_rate(
    d: int, layers: int, ff: int, dim: int = 216, batch: int = 32, window: int = 120, steps: int = 3
) -> float:
    """Optimiser steps/s of a denoiser-shaped transformer (input proj, encoder, output proj; fp32)."""
    enc = torch.nn.TransformerEncoder(torch.nn.TransformerEncoderLayer(d, 4, ff, batch_first=True), layers)
    model = torch.nn.Sequential(torch.nn.Linear(dim * 2 + 256, d), enc, torch.nn.Linear(d, dim))
    opt = torch.optim.Adam(model.parameters(), 2e-4)
    x = torch.randn(batch, window + 1, dim * 2 + 256)
    y = torch.randn(batch, window + 1, dim)

    def step(_: int) -> None:
        opt.zero_grad()
        torch.nn.functional.l1_loss(model(x), y).backward()
        opt.step()

    step(0)
    return rate(step, steps)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=120)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--windows", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--skip-paper-model", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    tmp = Path(tempfile.mkdtemp(prefix="bench_loader_"))
    try:
        objs = [f"box_{i}" for i in range(8)]
        write_objects(tmp / "objects", objs)
        recs = synthetic_records(args.episodes, args.frames, objs)
        cfg = ShardsConfig.model_validate({"split": {"val_fraction": 0.0}})
        t = time.perf_counter()
        fig = build_dataset([("refine", "bench", recs)], tmp / "objects", tmp / "ds", cfg, sdf=None)
        build_s = time.perf_counter() - t
        store = HOIDataStore(tmp / "ds")
        store_bytes = sum(p.stat().st_size for p in (tmp / "ds" / "store.zarr").rglob("*") if p.is_file())
        raw_bytes = fig["frames"] * (4 * (3 + 9 + 72 + 132 + 3) + 4)

        ds = HOIWindowDataset(tmp / "ds", "train", window=120, stride=30)
        t = time.perf_counter()
        ds.window_features(0)  # triggers the once-per-worker load of whole blocks
        load_s = time.perf_counter() - t
        rng = np.random.default_rng(0)
        order = rng.integers(0, len(ds), args.windows)
        n = min(args.windows, len(order))
        item_rate = rate(lambda i: ds[int(order[i])], n)
        loader = make_loader(ds, batch_size=32, shuffle=True)
        t = time.perf_counter()
        got = 0
        for b in loader:
            got += len(b["motion"])
            if got >= n:
                break
        batch_rate = got / (time.perf_counter() - t)
        frames = ds._frames
        bases = np.asarray([ds._offsets[int(e)] + int(s) for e, s in ds.index[order]])
        raw_rate = rate(lambda i: frames[bases[i] : bases[i] + 120].copy(), n)

        reader = store.reader
        import zarr

        arrays = {
            k: zarr.open_array(zarr.storage.LocalStore(tmp / "ds" / "store.zarr"), path=f"data/{k}", mode="r")
            for k in reader.array_names
        }
        m = min(200, n)
        zarr_rate = rate(lambda i: [a[bases[i] : bases[i] + 120] for a in arrays.values()], m)
        cached_rate = rate(
            lambda i: [reader.read_frames(k, bases[i], bases[i] + 120) for k in reader.array_names], n
        )

        smoke_steps = train_step_rate(128, 2, 256)
        paper_steps = None if args.skip_paper_model else train_step_rate(512, 4, 1024, steps=2)

        rows = [
            (
                "dataset",
                f"{fig['episodes']} episodes, {fig['frames']} frames, {len(ds)} train windows (120, stride 30)",
            ),
            ("build_dataset (records → store + manifest + stats)", f"{build_s:.2f} s"),
            ("loader: first access (whole-block load + features)", f"{load_s:.2f} s"),
            ("loader item (cut+canon+pad+mask+bps)", f"{item_rate:,.0f} windows/s"),
            ("DataLoader batch 32, 0 workers", f"{batch_rate:,.0f} windows/s"),
            ("raw numpy slice of the same features", f"{raw_rate:,.0f} windows/s"),
            (
                "ratio loader item / raw slice",
                f"{item_rate / raw_rate:.4f}  (raw is {raw_rate / item_rate:.0f}x faster)",
            ),
            ("per-window zarr slicing (6 arrays)", f"{zarr_rate:,.0f} windows/s"),
            (
                "block-cached read_frames (6 arrays)",
                f"{cached_rate:,.0f} windows/s ({cached_rate / zarr_rate:.0f}x zarr)",
            ),
            (
                f"train step smoke model (d128 L2) batch 32, {args.threads} thr",
                f"{smoke_steps:.2f} steps/s = {32 * smoke_steps:,.0f} windows/s",
            ),
        ]
        if paper_steps is not None:
            rows.append(
                (
                    f"train step paper model (d512 L4) batch 32, {args.threads} thr",
                    f"{paper_steps:.2f} steps/s = {32 * paper_steps:,.0f} windows/s",
                )
            )
        rows += [
            ("loader headroom vs smoke model", f"{batch_rate / (32 * smoke_steps):.1f}x"),
            (
                "store size per 1,000 frames",
                f"{store_bytes / fig['frames'] * 1000 / 1e3:.1f} kB "
                f"(raw {raw_bytes / fig['frames'] * 1000 / 1e3:.1f} kB, zstd-3)",
            ),
        ]
        w = max(len(r[0]) for r in rows)
        print(f"{'measure':<{w}}  value")
        for k, v in rows:
            print(f"{k:<{w}}  {v}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
