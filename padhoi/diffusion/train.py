"""Training of the HOI denoiser: cosine schedule, x0 prediction, CHOIS's loss (``padhoi.diffusion.losses``: L1 on
x0 + contact, FK and object-point terms), Adam, grad accumulation, EMA, autocast (bf16 where supported), resumable
checkpoints, loss curve (total and per term).

Dataset items follow the ``padhoi.dataset.loader.HOIWindowDataset`` contract: ``motion (W, 216|220)``
canonical-frame window, ``bps (1024, 3)``, ``text`` str, ``length`` int, ``cond_mask (W, D)`` bool.
"""

from __future__ import annotations

import copy
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from padhoi.dataset.features import FEATURE_DIM, OBJ_XYZ, condition_mask
from padhoi.diffusion.configuration_diffusion import (
    DenoiserConfig,
    DiffusionConfig,
    ScheduleConfig,
    TrainConfig,
)
from padhoi.diffusion.losses import DenoiserLoss, LossWeights
from padhoi.diffusion.modeling_diffusion import HOIDenoiser, count_parameters
from padhoi.diffusion.sampling import HOISampler, Normalizer
from padhoi.diffusion.schedule import CosineSchedule
from padhoi.progress import progress_bar
from padhoi.safe_load import load_torch
from padhoi.text import CachedTextEncoder

MODEL_FILE = "model.pt"
NORMALIZER_FILE = "normalizer.npz"
CONFIG_FILE = "config.json"
LOSS_FILE = "losses.json"
LOSS_PLOT = "loss_curve.png"
TEXT_CACHE_FILE = "text_cache.npz"
TEMPLATE_FILE = "start_template.npz"
CHECKPOINT_FILE = "checkpoint.pt"
BASIS_FILE = (
    "bps_basis.npy"  # the training objects' BPS basis (guidance's object points), when the dataset had one
)


def resolve_device(device: str) -> torch.device:
    """'auto' → cuda when available else cpu; anything else as given (errors if CUDA is missing)."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"device={device!r} but CUDA is not available; use device='cpu' or 'auto'")
    return dev


def resolve_precision(precision: str, device: torch.device) -> torch.dtype | None:
    """Autocast dtype or None (fp32). 'auto': bf16 on bf16-capable CUDA, and on CPUs with AMX/AVX512-BF16."""
    if precision == "fp32":
        return None
    if precision == "bf16":
        return torch.bfloat16
    if device.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else None
    cap = torch.backends.cpu.get_cpu_capability()
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        flags = ""
    return (
        torch.bfloat16
        if ("amx_bf16" in flags or "avx512_bf16" in flags) and cap.startswith(("AVX512", "AMX"))
        else None
    )


def collate_windows(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Stack the fields the trainer needs; text stays a list of str."""
    return {
        "motion": torch.as_tensor(np.stack([np.asarray(i["motion"], np.float32) for i in items])),
        "cond_mask": torch.as_tensor(np.stack([np.asarray(i["cond_mask"], bool) for i in items])),
        "bps": torch.as_tensor(np.stack([np.asarray(i["bps"], np.float32) for i in items])),
        "length": torch.as_tensor([int(i["length"]) for i in items]),
        "text": [str(i["text"]) for i in items],
    }


def _select_dims(x: torch.Tensor | np.ndarray, dim: int, name: str):
    if x.shape[-1] == dim:
        return x
    if x.shape[-1] == 220 and dim == 216:
        return x[..., :216]
    raise ValueError(
        f"{name} has {x.shape[-1]} channels but model.use_contacts needs {dim}; "
        "build the shards with contacts or set diffusion.model.use_contacts=false"
    )


def fit_normalizer(dataset: Dataset, dim: int, max_windows: int, seed: int = 0) -> Normalizer:
    """Fit feature mean/std on up to ``max_windows`` windows (valid frames only)."""
    n = len(dataset)
    if n == 0:
        raise ValueError("the training dataset is empty: check the shards artifact and diffusion.train_split")
    idx = np.random.default_rng(seed).permutation(n)[:max_windows]
    frames = []
    for i in idx:
        item = dataset[int(i)]
        frames.append(
            _select_dims(np.asarray(item["motion"], np.float32), dim, "motion")[: int(item["length"])]
        )
    return Normalizer.fit(frames)


def checkpoint_tag(cfg: DiffusionConfig, data_key: str = "") -> str:
    """Identity of a training run for resuming: everything but the step budget and logging cadence."""
    train = cfg.train.model_dump(
        exclude={"steps", "checkpoint_every", "log_every", "checkpoint_dir", "device", "num_workers"}
    )
    blob = json.dumps(
        {
            "model": cfg.model.model_dump(),
            "schedule": cfg.schedule.model_dump(),
            "train": train,
            "text": cfg.text.model_dump(),
            "data": data_key,
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def start_template(dataset: Dataset) -> dict[str, Any]:
    """Canonical frame 0 ``(D,)`` + prompt + object id of the first window that opens an episode (item
    ``start == 0``; item 0 when the items carry no ``start``): the start pose ``padhoi generate`` begins from."""

    def pick(item: dict[str, Any]) -> dict[str, Any]:
        return {
            "frame0": np.asarray(item["motion"], np.float32)[0],
            "text": str(item["text"]),
            "object_id": str(item.get("object_id", "")),
        }

    for i in range(len(dataset)):
        item = dataset[i]
        if int(item.get("start", 0)) == 0:
            return pick(item)
    return pick(dataset[0])


def training_conditions(
    mask: torch.Tensor, lengths: torch.Tensor, tc: TrainConfig, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Randomise the loader's CHOIS condition mask ``(B, W, D)`` bool and valid ``lengths (B,)`` so that training
    covers every condition pattern ``generate_long_horizon`` gives the model (the train/sample match):

    - ``short_window_prob``: valid length cut to a random value in ``[overlap + 2, length − 1]`` and the mask rebuilt
      for it (``features.condition_mask``) — the padded last window of a long sequence;
    - ``last_xy_only_prob``: the last valid frame's object condition is xy only (no z) — every window but the last
      with ``condition_window_end = "all"``; of those, ``last_free_prob`` drop it entirely — every window but the last
      with ``"final_only"``;
    - ``overlap_condition_prob``: the first ``overlap`` frames carry the full state (dims 0:216) — every window but
      the first.

    Draws are independent per window (CPU generator; default torch's global one). Returns new tensors."""
    b, w, d = mask.shape
    dev = mask.device
    u = torch.rand(b, 5, generator=generator).to(dev)
    lengths = lengths.clone()
    mask = mask.clone()
    lo = tc.overlap + 2
    short = (u[:, 0] < tc.short_window_prob) & (lengths > lo)
    for i in torch.nonzero(short).flatten().tolist():
        n = int(lo + torch.floor(u[i, 3] * (int(lengths[i]) - lo)).item())  # in [lo, length − 1]
        lengths[i] = n
        mask[i] = torch.as_tensor(condition_mask(w, n, d), device=dev)
    xy_only = (u[:, 1] < tc.last_xy_only_prob) & (lengths > tc.overlap)  # never strip the given start frames
    rows = torch.nonzero(xy_only).flatten()
    mask[rows, lengths[rows] - 1, OBJ_XYZ.stop - 1] = False  # object z of the last valid frame
    free = torch.nonzero(xy_only & (u[:, 4] < tc.last_free_prob)).flatten()
    mask[free, lengths[free] - 1, OBJ_XYZ.start : OBJ_XYZ.stop - 1] = False  # and its object xy
    overlap = (u[:, 2] < tc.overlap_condition_prob)[:, None, None] & (
        torch.arange(w, device=dev) < tc.overlap
    )[None, :, None]
    overlap = overlap & (torch.arange(d, device=dev) < FEATURE_DIM)[None, None, :]
    return mask | overlap, lengths


@torch.no_grad()
def ema_update(ema: torch.nn.Module, model: torch.nn.Module, decay: float) -> None:
    for pe, pm in zip(ema.parameters(), model.parameters(), strict=False):
        pe.lerp_(pm.detach(), 1.0 - decay)


@dataclass
class TrainResult:
    steps: int
    resumed_from: int
    final_loss: float
    steps_per_second: float | None  # None when nothing was trained (resumed a finished checkpoint)
    parameters: int
    precision: str
    device: str


def _plot_losses(losses: list[tuple[int, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3))
    if losses:
        s, v = zip(*losses, strict=False)
        ax.plot(s, v)
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("L1 loss (normalised x0)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def train_diffusion(
    cfg: DiffusionConfig,
    dataset: Dataset,
    out_dir: str | Path,
    text: CachedTextEncoder,
    checkpoint_dir: str | Path | None = None,
    progress: Callable[[float, str], None] | None = None,
) -> TrainResult:
    """Train (or resume) the denoiser and write the model folder ``out_dir``:
    ``model.pt`` (EMA weights), ``config.json``, ``normalizer.npz``, ``losses.json``, ``loss_curve.png``,
    ``text_cache.npz``, ``start_template.npz``. Checkpoints go to ``checkpoint_dir`` (default
    ``out_dir/checkpoints``); a later call with the same checkpoint folder continues from the last one."""
    tc = cfg.train
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_dir = Path(checkpoint_dir or tc.checkpoint_dir or out_dir / "checkpoints")
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path = ckpt_dir / CHECKPOINT_FILE
    device = resolve_device(tc.device)
    amp_dtype = resolve_precision(tc.precision, device)
    torch.manual_seed(tc.seed)
    dim = cfg.model.feature_dim

    model = HOIDenoiser(cfg.model).to(device)
    ema = copy.deepcopy(model).eval()
    for p in ema.parameters():
        p.requires_grad_(False)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr)
    schedule = CosineSchedule(cfg.schedule)
    losses: list[tuple[int, float]] = []
    term_log: list[dict[str, float]] = []  # per log point: step and the mean of each loss term
    start = 0
    if ckpt_path.exists():
        state = load_torch(ckpt_path, map_location=device, what="diffusion checkpoint")
        if state.get("tag") != checkpoint_tag(cfg, state.get("data_key", "")):
            raise RuntimeError(
                f"checkpoint {ckpt_path} was written by a different configuration; "
                "delete it or point train.checkpoint_dir elsewhere"
            )
        model.load_state_dict(state["model"])
        ema.load_state_dict(state["ema"])
        opt.load_state_dict(state["opt"])
        start, losses = int(state["step"]), [tuple(x) for x in state["losses"]]
        term_log = [dict(x) for x in state.get("loss_terms", [])]
        normalizer = Normalizer(
            *(np.asarray(torch.as_tensor(state[k]).cpu()) for k in ("norm_mean", "norm_std"))
        )
        torch.set_rng_state(state["rng"])
    elif hasattr(dataset, "stats"):  # HOIWindowDataset: training stats stored with the dataset
        mean, std = dataset.stats
        normalizer = Normalizer(np.asarray(mean)[:dim], np.asarray(std)[:dim])
    else:
        normalizer = fit_normalizer(dataset, dim, tc.max_norm_windows, tc.seed)
    data_key = getattr(dataset, "key", "")
    basis = getattr(dataset, "bps_basis", None)  # HOIWindowDataset: the objects' BPS basis (L_obj's points)
    loss_fn = DenoiserLoss(
        normalizer.mean,
        normalizer.std,
        basis,
        LossWeights(tc.w_contact, tc.w_fk, tc.w_obj, tc.obj_points),
        device,
    )

    loader = DataLoader(
        dataset,
        batch_size=tc.batch_size,
        shuffle=True,
        drop_last=len(dataset) >= tc.batch_size,
        collate_fn=collate_windows,
        num_workers=tc.num_workers,
        multiprocessing_context="spawn" if tc.num_workers > 0 else None,
        generator=torch.Generator().manual_seed(tc.seed + start),
    )

    def batches():
        while True:
            yield from loader

    it = batches()

    def save_checkpoint(step: int) -> None:
        tmp = ckpt_path.with_suffix(".tmp")
        torch.save(
            {
                "tag": checkpoint_tag(cfg, data_key),
                "data_key": data_key,
                "step": step,
                "model": model.state_dict(),
                "ema": ema.state_dict(),
                "opt": opt.state_dict(),
                "losses": losses,
                "loss_terms": term_log,
                "rng": torch.get_rng_state(),
                "norm_mean": torch.from_numpy(normalizer.mean),  # tensors: the file loads with weights_only
                "norm_std": torch.from_numpy(normalizer.std),
            },
            tmp,
        )
        tmp.replace(ckpt_path)

    model.train()
    t0 = time.perf_counter()
    running, count, running_terms = 0.0, 0, {}
    bar = progress_bar(range(start, tc.steps), desc="diffusion train", leave=False, enabled=start < tc.steps)
    for step in bar:
        opt.zero_grad(set_to_none=True)
        for _ in range(tc.grad_accum):
            batch = next(it)
            motion = _select_dims(batch["motion"], dim, "motion").to(device)
            mask = _select_dims(batch["cond_mask"], dim, "cond_mask").to(device)
            mask, lengths = training_conditions(mask, batch["length"].to(device), tc)
            x0 = normalizer.normalize(motion)
            emb = torch.as_tensor(text.encode(batch["text"]), device=device)
            with torch.autocast(device.type, dtype=amp_dtype or torch.float32, enabled=amp_dtype is not None):
                loss, parts = loss_fn(model, schedule, x0, mask, batch["bps"].to(device), emb, lengths)
            (loss / tc.grad_accum).backward()
            running += float(loss.detach())
            for k, v in parts.items():
                running_terms[k] = running_terms.get(k, 0.0) + v
            count += 1
        opt.step()
        if step + 1 > tc.ema_start:
            ema_update(ema, model, tc.ema_decay)
        else:
            ema.load_state_dict(model.state_dict())
        done = step + 1
        if done % tc.log_every == 0 or done == tc.steps:
            losses.append((done, running / max(count, 1)))
            term_log.append({"step": done, **{k: v / max(count, 1) for k, v in running_terms.items()}})
            bar.set_postfix(loss=f"{losses[-1][1]:.4f}")
            running, count, running_terms = 0.0, 0, {}
            if progress:
                progress(done / tc.steps, f"step {done}/{tc.steps} loss {losses[-1][1]:.4f}")
        if done % tc.checkpoint_every == 0 or done == tc.steps:
            save_checkpoint(done)
    elapsed = time.perf_counter() - t0
    trained = max(tc.steps - start, 0)

    template = start_template(dataset)
    torch.save({"ema": ema.state_dict(), "step": max(start, tc.steps)}, out_dir / MODEL_FILE)
    (out_dir / CONFIG_FILE).write_text(cfg.model_dump_json(indent=2))
    normalizer.save(out_dir / NORMALIZER_FILE)
    if basis is not None:
        np.save(out_dir / BASIS_FILE, np.asarray(basis, np.float32))
    (out_dir / LOSS_FILE).write_text(
        json.dumps({"losses": losses, "terms": term_log, "bps_basis": basis is not None}, indent=1)
    )
    _plot_losses(losses, out_dir / LOSS_PLOT)
    text.save(out_dir / TEXT_CACHE_FILE)
    np.savez(
        out_dir / TEMPLATE_FILE,
        frame0=template["frame0"],
        text=np.array(template["text"]),
        object_id=np.array(template["object_id"]),
    )
    return TrainResult(
        steps=max(start, tc.steps),
        resumed_from=start,
        final_loss=float(losses[-1][1]) if losses else float("nan"),
        steps_per_second=trained / elapsed if trained and elapsed > 0 else None,
        parameters=count_parameters(model),
        precision=str(amp_dtype or "fp32").replace("torch.", ""),
        device=str(device),
    )


@dataclass
class TrainedDiffusion:
    """A loaded diffusion artifact: sampler, config, cached text encoder, and a start-pose template."""

    sampler: HOISampler
    config: DiffusionConfig
    text: CachedTextEncoder
    start_frame: np.ndarray  # (D_data,) canonical frame-0 features of a training window (human start pose)
    path: Path
    start_object_id: str = ""  # object of that window ("" when the artifact predates it)
    bps_basis: np.ndarray | None = None  # (P, 3) the training objects' BPS basis (None: the dataset had none)


def load_trained(model_dir: str | Path, device: str = "auto") -> TrainedDiffusion:
    """Load the EMA model written by ``train_diffusion`` (or the ``diffusion`` stage artifact)."""
    model_dir = Path(model_dir)
    missing = [f for f in (MODEL_FILE, CONFIG_FILE, NORMALIZER_FILE) if not (model_dir / f).exists()]
    if missing:
        raise FileNotFoundError(
            f"{model_dir} is not a diffusion artifact (missing {missing}); "
            "pass the folder written by the 'diffusion' stage"
        )
    cfg = DiffusionConfig.model_validate_json((model_dir / CONFIG_FILE).read_text())
    dev = resolve_device(device)
    model = HOIDenoiser(cfg.model)
    model.load_state_dict(
        load_torch(model_dir / MODEL_FILE, map_location="cpu", what="diffusion model file")["ema"]
    )
    sampler = HOISampler(model, Normalizer.load(model_dir / NORMALIZER_FILE), cfg.schedule, dev)
    text = CachedTextEncoder(
        cfg.text, model_dir / TEXT_CACHE_FILE if (model_dir / TEXT_CACHE_FILE).exists() else None
    )
    text.cache_path = None  # never write into a (read-only) artifact
    with np.load(model_dir / TEMPLATE_FILE) as t:
        start = t["frame0"].astype(np.float32)
        start_object = str(t["object_id"]) if "object_id" in t.files else ""
    basis = np.load(model_dir / BASIS_FILE, allow_pickle=False) if (model_dir / BASIS_FILE).exists() else None
    return TrainedDiffusion(sampler, cfg, text, start, model_dir, start_object, basis)


__all__ = [
    "DenoiserConfig",
    "ScheduleConfig",
    "TrainResult",
    "TrainedDiffusion",
    "fit_normalizer",
    "load_trained",
    "resolve_device",
    "resolve_precision",
    "train_diffusion",
    "training_conditions",
]
