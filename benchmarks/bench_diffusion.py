"""Benchmark: diffusion training steps/s (fp32 vs bf16 autocast), seconds per 120-frame sample
DDPM-1000 vs DDIM-50 (same run), and metric evaluation time.

Usage: python benchmarks/bench_diffusion.py [--size smoke|paper] [--batch 8] [--threads 2] [--device cpu]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from padhoi.diffusion.configuration_diffusion import DenoiserConfig, ScheduleConfig
from padhoi.diffusion.modeling_diffusion import HOIDenoiser, count_parameters
from padhoi.diffusion.sampling import HOISampler, Normalizer
from padhoi.diffusion.schedule import CosineSchedule
from padhoi.diffusion.train import diffusion_loss
from padhoi.metrics import (contact_scores, foot_sliding, hand_contact, hand_penetration, hand_signed_distance, mpjpe,
                            object_orientation_error)

SIZES = {
    "smoke": dict(d_model=64, num_layers=2, num_heads=2, head_dim=32, ff_dim=128, bps_hidden=64, bps_dim=32, dropout=0.0),
    "paper": dict(),
}


def bench_train(cfg, batch, device, dtype, steps=5):
    model = HOIDenoiser(cfg).to(device)
    opt = torch.optim.Adam(model.parameters(), 2e-4)
    sched = CosineSchedule(ScheduleConfig())
    x0 = torch.randn(batch, 120, 216, device=device)
    mask = torch.zeros_like(x0, dtype=torch.bool)
    mask[:, 0] = True
    bps, text, lengths = torch.randn(batch, 1024, 3, device=device), torch.randn(batch, 384, device=device), torch.full((batch,), 120, device=device)

    def step():
        opt.zero_grad()
        with torch.autocast(device.type, dtype=dtype or torch.float32, enabled=dtype is not None):
            loss = diffusion_loss(model, sched, x0, mask, bps, text, lengths)
        loss.backward()
        opt.step()

    step()
    if device.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return steps / (time.perf_counter() - t0), count_parameters(model)


def bench_sampling(cfg, device, ddpm_steps=1000, ddim_steps=50, batch=1):
    model = HOIDenoiser(cfg)
    sampler = HOISampler(model, Normalizer(np.zeros(216), np.ones(216)), ScheduleConfig(num_steps=ddpm_steps), device)
    known = np.zeros((batch, 120, 216), np.float32)
    mask = np.zeros_like(known, bool)
    mask[:, 0] = True
    args = (known, mask, np.zeros((batch, 1024, 3)), np.zeros((batch, 384)))
    sampler.sample(*args, method="ddim", steps=2)  # warm-up
    out = {}
    for name, method, steps in (("DDPM-1000", "ddpm", ddpm_steps), (f"DDIM-{ddim_steps}", "ddim", ddim_steps)):
        t0 = time.perf_counter()
        sampler.sample(*args, method=method, steps=steps)
        out[name] = (time.perf_counter() - t0) / batch
    return out


def bench_metrics(windows=64):
    rng = np.random.default_rng(0)
    sdf = lambda p: np.linalg.norm(np.maximum(np.abs(p) - 0.2, 0), axis=-1) + np.minimum((np.abs(p) - 0.2).max(-1), 0)  # noqa: E731
    eye = np.tile(np.eye(3), (120, 1, 1))
    t_obj = rng.normal(size=(120, 3))
    joints = [rng.normal(size=(120, 24, 3)) for _ in range(windows)]
    verts = rng.normal(size=(120, 1400, 3))  # ~ two SMPL-size hand vertex sets
    t0 = time.perf_counter()
    for j in joints:
        c = hand_contact(hand_signed_distance(j, t_obj, eye, sdf))
        contact_scores(c, c)
        mpjpe(j, j)
        foot_sliding(j)
        object_orientation_error(eye, eye)
    per_window_joint = (time.perf_counter() - t0) / windows
    t0 = time.perf_counter()
    for _ in range(5):
        hand_penetration(verts, t_obj, eye, sdf)
    per_window_phand = (time.perf_counter() - t0) / 5
    return per_window_joint, per_window_phand


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="paper", choices=list(SIZES))
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--ddpm-steps", type=int, default=1000)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    cfg = DenoiserConfig(**SIZES[args.size])
    print(f"device={device} threads={args.threads} size={args.size} batch={args.batch}")
    print("| measurement | value |\n|---|---:|")
    for label, dtype in (("fp32", None), ("bf16 autocast", torch.bfloat16)):
        sps, n = bench_train(cfg, args.batch, device, dtype)
        print(f"| train steps/s ({label}, batch {args.batch}, {n / 1e6:.1f}M params) | {sps:.3f} |")
    for name, sec in bench_sampling(cfg, device, args.ddpm_steps).items():
        print(f"| s per 120-frame sample, {name} (batch 1) | {sec:.2f} |")
    j, p = bench_metrics()
    print(f"| metrics per 120-frame window, joint-based (contact, MPJPE, FS, O_obj) | {j * 1e3:.2f} ms |")
    print(f"| P_hand per 120-frame window (1,400 hand vertices, box SDF) | {p * 1e3:.1f} ms |")


if __name__ == "__main__":
    main()
