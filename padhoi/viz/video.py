"""The one video writer of the project: MP4 via the ffmpeg bundled in imageio-ffmpeg, or GIF; and frame strips (PNG)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


def write_video(frames, path: str | os.PathLike, fps: float = 30.0) -> Path:
    """Write ``frames`` (list of / array ``(N, H, W, 3)`` uint8) to ``path``; ``.mp4`` (H.264, yuv420p,
    sizes padded to even) or ``.gif`` by suffix. Written to a temporary file beside ``path`` and renamed."""
    p = Path(path)
    arr = np.asarray(frames) if not isinstance(frames, np.ndarray) else frames
    if arr.ndim != 4 or arr.shape[-1] != 3 or arr.shape[0] == 0:
        raise ValueError(f"write_video: frames must be (N>0, H, W, 3) uint8, got {arr.shape}")
    if arr.dtype != np.uint8:
        raise ValueError(
            f"write_video: frames dtype must be uint8, got {arr.dtype} (scale to 0..255 and cast)"
        )
    if fps <= 0:
        raise ValueError(f"write_video: fps must be > 0, got {fps}")
    suffix = p.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"write_video: {p} must end in .mp4 or .gif")
    import imageio.v2 as imageio

    def write(tmp: str) -> None:
        if suffix == ".mp4":
            h, w = arr.shape[1:3]
            padded = np.pad(arr, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            with imageio.get_writer(
                tmp,
                format="FFMPEG",
                mode="I",
                fps=fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=1,
            ) as wr:
                for f in padded:
                    wr.append_data(f)
        else:
            imageio.mimsave(tmp, list(arr), format="GIF", duration=1.0 / fps, loop=0)

    return _publish(p, write)


def _publish(p: Path, write) -> Path:
    """Run ``write(tmp_path)`` on a temporary file beside ``p`` (same suffix), then rename it to ``p``."""
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp_", suffix=p.suffix, dir=p.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, p)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return p


def write_strip(frames, path: str | os.PathLike) -> Path:
    """Write ``frames`` ``(N, H, W, 3)`` uint8 side by side as one PNG at ``path`` (temporary file, then renamed)."""
    p = Path(path)
    arr = np.asarray(frames)
    if arr.ndim != 4 or arr.shape[-1] != 3 or arr.shape[0] == 0 or arr.dtype != np.uint8:
        raise ValueError(f"write_strip: frames must be (N>0, H, W, 3) uint8, got {arr.shape} {arr.dtype}")
    if p.suffix.lower() != ".png":
        raise ValueError(f"write_strip: {p} must end in .png")
    import imageio.v2 as imageio

    return _publish(p, lambda tmp: imageio.imwrite(tmp, np.concatenate(list(arr), axis=1)))


STRIP_FRAMES = 8  # frames in the strip PNG beside every video
STRIP_HEIGHT = 360  # px: strip frames are scaled to this height when taller (the video keeps its size)


def strip_frames(
    frames: list[np.ndarray], n: int = STRIP_FRAMES, height: int = STRIP_HEIGHT
) -> list[np.ndarray]:
    """``n`` evenly spaced frames of ``frames`` (first and last included), scaled to ``height`` px when taller."""
    from PIL import Image

    idx = np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int)
    out = []
    for i in idx:
        f = np.asarray(frames[i])
        if f.shape[0] > height:
            w = round(f.shape[1] * height / f.shape[0])
            f = np.asarray(Image.fromarray(f).resize((w, height), Image.Resampling.LANCZOS))
        out.append(f)
    return out


def strip_path(video: str | os.PathLike) -> Path:
    """Where a video's frame strip goes: ``<video stem>_strip.png`` beside it."""
    v = Path(video)
    return v.with_name(f"{v.stem}_strip.png")


def write_video_and_strip(frames, path: str | os.PathLike, fps: float = 30.0) -> tuple[Path, Path]:
    """``write_video`` plus an 8-frame strip (``strip_frames``) at ``strip_path(path)``: every video the project
    writes for people to look at has one, so a reader can look without a player. Returns (video, strip)."""
    video = write_video(frames, path, fps=fps)
    return video, write_strip(strip_frames(list(frames)), strip_path(video))


__all__ = [
    "STRIP_FRAMES",
    "strip_frames",
    "strip_path",
    "write_strip",
    "write_video",
    "write_video_and_strip",
]
