"""Training-checkpoint folders (``<checkpoint_dir>/<task>/latest`` or ``best``, layout in ``padhoi.rl.train``) as
experts and as repository copies: export ``policy.pt``/``disc.pt`` into one, load its expert without writing into it,
and compact a resumable checkpoint (the AMP policy replay dropped). Every file is read as data only
(``padhoi.rl.checkpoint_io``, ``padhoi.safe_load``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import torch

from padhoi.rl.checkpoint_io import (
    LEGACY_NORMALISER_FILE,
    NORMALISER_FILE,
    has_normaliser,
    load_ppo,
    read_normaliser,
)
from padhoi.rl.configuration_rl import TaskTrainConfig
from padhoi.rl.policy import ExpertPolicy
from padhoi.safe_load import load_torch

ACTIVATION = "relu"  # the actor/critic activation of every trained expert (ExpertPolicy's name for nn.ReLU)


def export_checkpoint(folder: str | Path) -> Path:
    """Write ``policy.pt`` (actor + observation normaliser) and ``disc.pt`` (discriminator scorer) into a training
    checkpoint folder that holds only ``ppo.zip`` / ``vecnormalize.json`` (or ``.pkl``) / ``amp.pt`` (``latest`` or a
    copy of it), so that ``experts evaluate`` / ``ship`` take it like ``best``. Existing files are kept; returns the
    folder. Every file is read as data only (``padhoi.rl.checkpoint_io``, ``padhoi.safe_load``)."""
    folder = Path(folder)
    state = json.loads((folder / "state.json").read_text()) if (folder / "state.json").exists() else {}
    if not (folder / "policy.pt").exists():
        if not (folder / "ppo.zip").exists() or not has_normaliser(folder):
            raise FileNotFoundError(
                f"{folder}: neither policy.pt nor ppo.zip + {NORMALISER_FILE} (a training checkpoint "
                "folder <dir>/<task>/latest or best is expected)"
            )
        model = load_ppo(folder / "ppo.zip", device="cpu")
        norm = read_normaliser(folder)
        task = state.get("task") or folder.parent.name
        ExpertPolicy.from_sb3(task, model, norm.obs_rms(), ACTIVATION, norm.clip_obs).save(
            folder / "policy.pt"
        )
    if not (folder / "disc.pt").exists() and (folder / "amp.pt").exists():
        amp = load_torch(folder / "amp.pt", map_location="cpu")
        cfg = state.get("config") or {}
        torch.save(
            {
                "disc": amp["disc"],
                "hidden": amp["hidden"],
                "objective": amp["objective"],
                "dim": amp["dim"],
                "reward_clip": float(cfg.get("style_reward_clip", TaskTrainConfig().style_reward_clip)),
            },
            folder / "disc.pt",
        )
    return folder


def policy_from_folder(folder: str | Path) -> ExpertPolicy:
    """The expert in ``folder`` without writing into it: a shipped folder's ``policy.pt``, or a training checkpoint
    (``latest``/``best``, possibly of a live run) copied to a temporary folder and exported there."""
    import tempfile

    folder = Path(folder)
    if (folder / "policy.pt").exists() and not (folder / "ppo.zip").exists():
        return ExpertPolicy.load(folder / "policy.pt")
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / folder.name
        shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("policy.pt", "disc.pt"))
        return ExpertPolicy.load(export_checkpoint(copy) / "policy.pt")


CHECKPOINT_FILES = ("ppo.zip", NORMALISER_FILE, "amp.pt", "state.json")  # older runs: LEGACY_NORMALISER_FILE


def compact_checkpoint(src: str | Path, dst: str | Path) -> Path:
    """Copy the resumable training checkpoint ``src`` (``<dir>/<task>/latest``) to ``dst`` without the AMP policy-replay
    slice (≈ 55 MB; the discriminator, its optimiser and everything else kept), ≈ 1.5 MB in all, small enough to keep in
    the repository so training accumulates across machines. Resuming from it refills the replay in the first rollouts.
    Written to ``<dst>.tmp`` and renamed; returns ``dst``."""
    src, dst = Path(src), Path(dst)
    missing = [
        f
        for f in CHECKPOINT_FILES
        if not (src / f).exists() and not (f == NORMALISER_FILE and (src / LEGACY_NORMALISER_FILE).exists())
    ]
    if missing:
        raise FileNotFoundError(
            f"{src}: not a training checkpoint (missing {missing}); give <checkpoint_dir>/<task>/latest"
        )
    tmp = dst.with_name(dst.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for f in ("ppo.zip", NORMALISER_FILE, LEGACY_NORMALISER_FILE, "state.json"):
        if (src / f).exists():
            shutil.copy2(src / f, tmp / f)
    amp = load_torch(src / "amp.pt", map_location="cpu")
    amp["replay"] = torch.zeros((0, int(amp["dim"])), dtype=torch.float32)
    torch.save(amp, tmp / "amp.pt")
    if dst.exists():
        shutil.rmtree(dst)
    tmp.rename(dst)
    return dst
