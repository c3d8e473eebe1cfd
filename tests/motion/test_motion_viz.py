"""Video writer and the ``viz motion`` command."""

from __future__ import annotations

import numpy as np
import pytest

from padhoi.viz.video import write_video


def test_write_video_mp4_gif_and_errors(tmp_path):
    frames = [np.full((33, 40, 3), k * 20, np.uint8) for k in range(5)]
    for ext in ("mp4", "gif"):
        p = write_video(frames, tmp_path / f"v.{ext}", fps=10)
        assert p.stat().st_size > 100
    import imageio.v2 as imageio

    assert len(imageio.mimread(tmp_path / "v.gif")) == 5
    with pytest.raises(ValueError, match="uint8"):
        write_video(np.zeros((2, 8, 8, 3)), tmp_path / "x.mp4")
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        write_video(frames, tmp_path / "x.avi")


def test_viz_motion_cli(tmp_path):
    from typer.testing import CliRunner

    from padhoi.viz.cli import app

    out = tmp_path / "walk.gif"
    res = CliRunner().invoke(
        app,
        ["motion", "deepmimic:walk", "--out", str(out), "--max-frames", "3", "--size", "160", "--still", "1"],
    )
    assert res.exit_code == 0, res.output
    assert out.exists() and (tmp_path / "walk_f0001.png").exists()
    still = __import__("imageio.v2", fromlist=["imread"]).imread(tmp_path / "walk_f0001.png")
    assert still.shape[:2] == (160, 160) and still.std() > 5  # something was drawn
    bad = CliRunner().invoke(app, ["motion", "deepmimic:moonwalk", "--out", str(out)])
    assert bad.exit_code != 0 and "moonwalk" in bad.output
