"""Tiny synthetic HOI windows following the HOIWindowDataset item contract."""

import numpy as np
import torch

from padhoi.dataset.features import canonicalize_window, condition_mask, sequence_to_features
from padhoi.diffusion.configuration_diffusion import DenoiserConfig, DiffusionConfig
from padhoi.geometry.rotations import matrix_to_rot6d, yaw_matrix

PROMPTS = [
    "A person approaches a box, picks it up, and places it in the designated location.",
    "A person approaches and sits on a chair.",
]


def synthetic_world_window(rng, frames):
    """A person walking along its heading carrying an object in front (world frame)."""
    rest = rng.normal(scale=0.25, size=(24, 3))
    rest[0] = 0.0
    rest[:, 2] += 0.9
    yaw = rng.uniform(-np.pi, np.pi)
    speed = rng.uniform(0.5, 1.2) / 30.0
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    origin = np.array([*rng.uniform(-2, 2, size=2), 0.0])
    t = np.arange(frames)[:, None]
    pelvis = origin + t * speed * fwd
    R = yaw_matrix(np.array(yaw))
    joints = pelvis[:, None, :] + (rest @ R.T)[None]
    rot6d = np.broadcast_to(matrix_to_rot6d(R), (frames, 22, 6)).copy()
    obj_t = pelvis + 0.4 * fwd + np.array([0, 0, 0.1])
    obj_r = np.broadcast_to(R, (frames, 3, 3)).copy()
    contacts = np.zeros((frames, 4))
    contacts[:, :2] = 1
    return sequence_to_features(joints, rot6d, obj_t, obj_r, contacts)


class SyntheticWindows(torch.utils.data.Dataset):
    def __init__(self, n=16, window=32, seed=0, bps_points=16):
        rng = np.random.default_rng(seed)
        self.items = []
        bps = [rng.normal(scale=0.2, size=(bps_points, 3)).astype(np.float32) for _ in range(2)]
        for i in range(n):
            length = window if i % 4 else window - 6
            world = synthetic_world_window(rng, window)
            canon_motion, canon = canonicalize_window(world)
            canon_motion[length:] = 0.0
            self.items.append(
                {
                    "motion": canon_motion.astype(np.float32),
                    "bps": bps[i % 2],
                    "text": PROMPTS[i % 2],
                    "object_id": f"obj{i % 2}",
                    "length": length,
                    "canon": canon,
                    "cond_mask": condition_mask(window, length, 220),
                }
            )
        self.key = f"synthetic-{seed}"

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]


class HashTextEncoder:
    """Deterministic stand-in text encoder (no model load) with the MiniLM dimension."""

    name = "minilm"
    dim = 384

    def encode(self, prompts):
        out = []
        for p in prompts:
            r = np.random.default_rng(abs(hash(p)) % (2**32))
            v = r.normal(size=self.dim)
            out.append(v / np.linalg.norm(v))
        return np.asarray(out, np.float32)


def tiny_config(bps_points=16, **train):
    t = {
        "steps": 30,
        "batch_size": 8,
        "grad_accum": 1,
        "lr": 2e-3,
        "checkpoint_every": 10,
        "log_every": 5,
        "precision": "fp32",
        "device": "cpu",
        "max_norm_windows": 64,
        "overlap": 4,
    }
    t.update(train)
    return DiffusionConfig.model_validate(
        {
            "model": {
                "window": 32,
                "use_contacts": False,
                "d_model": 32,
                "num_layers": 1,
                "num_heads": 2,
                "head_dim": 16,
                "ff_dim": 64,
                "bps_points": bps_points,
                "bps_hidden": 32,
                "bps_dim": 16,
                "dropout": 0.0,
            },
            "schedule": {"num_steps": 50},
            "train": t,
            "sampling": {"ddim_steps": 5, "overlap": 4},
        }
    )


def stand_in_denoiser_config(window: int) -> DenoiserConfig:
    """The smallest valid ``DenoiserConfig`` of a ``window``-frame model, for the samplers tests stand in with
    (they read only its window and feature sizes)."""
    return DenoiserConfig(
        window=window,
        d_model=8,
        num_layers=1,
        num_heads=1,
        head_dim=4,
        ff_dim=8,
        bps_points=4,
        bps_hidden=4,
        bps_dim=4,
    )
