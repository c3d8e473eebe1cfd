"""``padhoi viz record``: the skinned anny body and the object rendered headless with MuJoCo (EGL here), a fixed camera
framing the clip, contact markers on contact frames only, and the CLI writing the video and its 8-frame strip for a
record artifact, a record file and a ``padhoi generate`` output folder."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner
from viz_fixtures import tpose_record

W, H = 160, 120  # px: small frames keep the tests fast (the CLI default is 640x480)


def _source(rec):
    from padhoi.viz.render_sources import ObjectTrack, RenderSource, attach_object_meshes

    src = RenderSource(rec, [ObjectTrack(rec.obj_id, rec.obj_trans, rec.obj_rot)], "test", "memory")
    return attach_object_meshes(src)


def _green(img: np.ndarray) -> np.ndarray:
    """Pixels whose colour is the contact markers' (green-dominant); nothing else in the scene is."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (g > r + 60) & (g > b + 60)


@pytest.fixture
def renderer(anny_body, empty_store):
    from padhoi.viz.mesh_render import RecordRenderer

    src = _source(tpose_record())
    with RecordRenderer(src, anny_body, W, H, shadows=False) as r:
        yield r


def test_the_renderer_runs_on_a_gl_backend_here():
    from padhoi.viz.mujoco_render import gl_backend

    assert gl_backend() in ("egl", "osmesa")


def test_a_frame_shows_the_lit_body_and_the_object(renderer):
    from padhoi.viz.mesh_render import LABEL_BODY, LABEL_OBJECT

    img = renderer.render(0, overlay=False)
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert img.std() > 20  # not a blank frame
    lab = renderer.labels(0)
    body = lab == LABEL_BODY
    assert 0.03 * W * H < body.sum() < 0.6 * W * H
    assert (lab == LABEL_OBJECT).sum() > 30
    assert img[body].mean() > 60  # lit, not a black silhouette
    assert renderer.src.objects[0].geometry.startswith(
        "placeholder"
    )  # no objects artifact in the empty store
    # the fixed camera frames the whole clip: no body pixel on the image border, in any frame
    for t in renderer.frames:
        b = renderer.labels(t) == LABEL_BODY
        assert not (b[0].any() or b[-1].any() or b[:, 0].any() or b[:, -1].any()), t


def test_body_pixels_lie_where_the_pelvis_projects(renderer):
    from padhoi.viz.mesh_render import LABEL_BODY

    rec = renderer.rec
    for t in (0, len(renderer.frames) - 1):
        lab = renderer.labels(t)
        col, row = renderer.project(rec.root_trans[t][None])[0]
        c, r = int(round(col)), int(round(row))
        assert 0 <= c < W and 0 <= r < H
        assert (lab[r - 1 : r + 2, c - 1 : c + 2] == LABEL_BODY).mean() > 0.5, (t, c, r)
        # the body's pixels are centred near the projected pelvis horizontally (T-pose: symmetric about it)
        cols = np.nonzero(lab == LABEL_BODY)[1]
        assert abs(np.median(cols) - col) < 0.15 * W


def test_contact_markers_appear_only_on_contact_frames(renderer):
    from padhoi.viz.mesh_render import LABEL_LEFT_MARKER, LABEL_RIGHT_MARKER

    contacts = renderer.rec.contacts
    for t in range(renderer.rec.num_frames):
        lab = renderer.labels(t)
        left, right = (lab == LABEL_LEFT_MARKER).sum(), (lab == LABEL_RIGHT_MARKER).sum()
        assert (left > 0) == bool(contacts[t, 0]), t
        assert (right > 0) == bool(contacts[t, 1]), t
        green = _green(renderer.render(t, overlay=False)).sum()
        assert (green > 0) == bool(contacts[t].any()), (t, green)
    # the markers sit on the hands: the left marker projects where the body's left hand joint does
    t = int(np.nonzero(contacts[:, 0])[0][0])
    lab = renderer.labels(t)
    rows, cols = np.nonzero(lab == LABEL_LEFT_MARKER)
    col, row = renderer.project(renderer.hand_positions(t)[:1])[0]
    assert abs(np.median(cols) - col) < 6 and abs(np.median(rows) - row) < 6


def test_the_overlay_counts_frames(renderer):
    a, b = renderer.render(1), renderer.render(1, overlay=False)
    corner = np.abs(a[: H // 4, : W // 2].astype(int) - b[: H // 4, : W // 2]).sum()
    assert corner > 0  # the text box is drawn top-left
    assert not np.array_equal(
        renderer.render(2)[: H // 4, : W // 2], a[: H // 4, : W // 2]
    )  # counter changed


def test_camera_framing_keeps_every_point_inside_the_image():
    from padhoi.viz.mesh_render import camera_axes, frame_points

    pts = np.random.default_rng(0).uniform([-2, -1, 0], [3, 1, 1.8], (200, 3))
    cam = frame_points(pts, azimuth=30.0, elevation=-15.0, fovy_deg=45.0, aspect=4 / 3)
    fwd, up, right = camera_axes(cam.azimuth, cam.elevation)
    q = pts - (cam.lookat - cam.distance * fwd)
    z = q @ fwd
    ty = np.tan(np.radians(22.5))
    u, v = (q @ right) / z / (ty * 4 / 3), (q @ up) / z / ty
    assert (z > 0).all() and np.abs(u).max() <= 1.0 and np.abs(v).max() <= 1.0
    assert max(np.abs(u).max(), np.abs(v).max()) > 0.85  # tight, not far away


def test_generate_output_and_multi_object_tracks_load(tmp_path):
    from padhoi.viz.render_sources import load_render_source

    rec = tpose_record(6)
    n = rec.num_frames
    c4 = np.concatenate([rec.contacts, np.zeros_like(rec.contacts)], 1).astype(np.float32)
    np.savez(
        tmp_path / "sequence.npz",
        root_trans=rec.root_trans,
        root_rot=rec.root_rot,
        local_rot=rec.local_rot,
        joints=np.zeros((n, 24, 3), np.float32),
        obj_trans=rec.obj_trans,
        obj_rot=rec.obj_rot,
        fps=np.array(30.0, np.float32),
        contacts=c4,
        object=np.array("box_000"),
        object_ids=np.array(["box_000", "chair_001"]),
        objects_trans=np.stack([rec.obj_trans, rec.obj_trans + [0, 1, 0]]),
        objects_rot=np.stack([rec.obj_rot, rec.obj_rot]),
        texts=np.array(["pick up the box"]),
    )
    src = load_render_source(tmp_path)
    assert src.kind == "generate" and src.record.num_frames == n
    assert np.array_equal(src.record.contacts, rec.contacts)
    assert [o.object_id for o in src.objects] == ["box_000", "chair_001"]
    assert np.allclose(src.objects[1].trans, rec.obj_trans + [0, 1, 0])
    assert src.record.text == "pick up the box"


def test_cli_writes_the_video_and_its_strip(tmp_path, anny_body, empty_store):
    import imageio.v2 as imageio

    from padhoi.motion.record import write_records
    from padhoi.viz.cli import app

    rec = tpose_record(8)
    write_records(tmp_path / "motions" / "records", [rec.replace(name="other"), rec])
    out = tmp_path / "clip.mp4"
    args = ["record", str(tmp_path / "motions"), "-i", "1", "--out", str(out)]
    res = CliRunner().invoke(app, [*args, "--width", str(W), "--height", str(H), "--no-shadows"])
    assert res.exit_code == 0, res.output
    strip = tmp_path / "clip_strip.png"
    assert out.stat().st_size > 1000 and strip.is_file()
    frames = imageio.mimread(out)
    assert len(frames) == rec.num_frames and frames[0].shape[:2] == (H, W)
    assert imageio.imread(strip).shape == (H, 8 * W, 3)
    assert "record 1 of 2" in res.output and "anny mesh" in res.output and "frames/s" in res.output
    # a record file works too; a bad index is a one-line usage error
    one = sorted((tmp_path / "motions" / "records").glob("*.npz"))[1]
    res = CliRunner().invoke(
        app, ["record", str(one), "--out", str(tmp_path / "one.gif"), "--width", "64", "--height", "48"]
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "one_strip.png").is_file()
    bad = CliRunner().invoke(app, [*args[:2], "-i", "5", "--out", str(tmp_path / "x.mp4")])
    assert bad.exit_code == 2 and "out of range" in bad.output
