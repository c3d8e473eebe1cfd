import json

import numpy as np
import pytest
from diffusion_fixtures import SyntheticWindows, tiny_config
from typer.testing import CliRunner

from padhoi.diffusion.cli import app, default_bps_basis, parse_waypoints, start_state
from padhoi.diffusion.train import train_diffusion
from padhoi.objects import ObjectsConfig, build_library, write_library

PROMPT = "carry the box"


def test_parse_waypoints():
    np.testing.assert_allclose(parse_waypoints("1,2; 3.5,-1"), [[1, 2], [3.5, -1]])


def _tiny_library_config():
    return ObjectsConfig.model_validate(
        {
            "boxes": {"count": 1},
            "tables": {"count": 0},
            "chairs": {"count": 0},
            "platforms": {"count": 0},
            "include_omomo_largebox": False,
            "bps_surface_samples": 2000,
        }
    )


@pytest.fixture(scope="module")
def tiny_library(tmp_path_factory):
    lib = build_library(_tiny_library_config())
    return lib, write_library(lib, tmp_path_factory.mktemp("objects"))


def _model(tmp_path, hash_text, bps_points):
    model = tmp_path / f"model{bps_points}"
    train_diffusion(
        tiny_config(bps_points=bps_points, steps=5), SyntheticWindows(bps_points=bps_points), model, hash_text
    )
    hash_text.encode(
        [PROMPT]
    )  # pre-cache the prompt: the CLI reads the artifact's cache, no text model loads
    hash_text.save(model / "text_cache.npz")
    return model


def _box_obj(path, size):
    """A closed box mesh (OBJ, 8 vertices, 12 triangles) of ``size`` (m), off-centre to test the recentring."""
    sx, sy, sz = size
    v = [(x * sx + 2.0, y * sy - 1.0, z * sz + 0.5) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))]
    path.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in v)
        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)
    )
    return path


def _generate(model, out, obj, *extra):
    return CliRunner().invoke(
        app,
        [
            "generate",
            "--object",
            str(obj),
            "--text",
            PROMPT,
            "--waypoints",
            "1,0;1.5,0.5;2,1",
            "--frames",
            "70",
            "--out",
            str(out),
            "--model",
            str(model),
            "--steps",
            "3",
            "--device",
            "cpu",
            *extra,
        ],
    )


def test_default_basis_is_the_library_basis(tiny_library):
    lib, _ = tiny_library
    np.testing.assert_array_equal(default_bps_basis(), lib.bps_basis)
    assert default_bps_basis().shape == (1024, 3)


def test_generate_cli_library_object_with_video(tmp_path, hash_text, tiny_library):
    lib, objects = tiny_library
    box = lib.ids[0]
    res = _generate(
        _model(tmp_path, hash_text, 1024),
        tmp_path / "run",
        box,
        "--objects",
        str(objects),
        "--video-stride",
        "7",
        "--inpaint",
    )
    assert res.exit_code == 0, res.output
    seq = np.load(tmp_path / "run" / "sequence.npz")
    assert seq["joints"].shape == (70, 24, 3) and seq["local_rot"].shape == (70, 21, 4)
    rest = lib[box].extents[2] / 2
    np.testing.assert_allclose(
        seq["obj_trans"][0], [1, 0, rest], atol=1e-5
    )  # start object at waypoint 0, resting
    np.testing.assert_allclose(seq["obj_trans"][-1], [2, 1, rest], atol=1e-5)  # final object xyz
    mid = int(np.round(np.linspace(0, 69, 3))[1])  # the middle waypoint is pinned at its frame
    np.testing.assert_allclose(seq["obj_trans"][mid, :2], [1.5, 0.5], atol=1e-5)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["windows"] == 3 and summary["object"] == box
    assert summary["conditions"] == "inpainted"
    assert max(summary[k] for k in ("start_error_m", "waypoint_error_max_m", "end_error_m")) < 1e-4
    jumps = seq["per_frame_jump"]  # issue 8: the seam figures are reported and measured on the output
    seams = [s + summary["overlap"] - 1 for s in summary["window_starts"][1:]]
    assert summary["max_joint_jump_at_seams_m"] == pytest.approx(float(jumps[seams].max()), abs=1e-6)
    others = np.delete(jumps, seams)
    assert summary["max_joint_jump_within_windows_m"] == pytest.approx(float(others.max()), abs=1e-6)
    assert summary["median_joint_jump_within_windows_m"] == pytest.approx(float(np.median(others)), abs=1e-6)
    assert summary["seam_blend_frames"] == 10 and summary["max_joint_jump_at_seams_before_blend_m"] > 0
    np.testing.assert_allclose(
        jumps, np.linalg.norm(np.diff(seq["joints"], axis=0), axis=-1).max(-1), atol=1e-5
    )
    video = tmp_path / "run" / "video.mp4"
    assert summary["video"] == str(video) and video.stat().st_size > 1000
    import imageio.v2 as imageio

    assert imageio.get_reader(video).count_frames() == 11  # frames 0, 7, ..., 63 and the last one, 69
    strip = imageio.imread(tmp_path / "run" / "video_strip.png")  # 8 of them side by side beside the video
    assert strip.shape[:2] == (360, 8 * 360)  # the 400 px square frames scaled to the strip's 360 px height


def test_generate_cli_unseen_mesh_uses_the_library_basis(tmp_path, hash_text, tiny_library):
    _, objects = tiny_library
    mesh = _box_obj(tmp_path / "crate.obj", (0.3, 0.2, 0.4))
    model = _model(tmp_path, hash_text, 1024)
    res = _generate(model, tmp_path / "run", mesh, "--no-video", "--inpaint")
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["object"] == "crate" and summary["object_source"] == "real"
    np.testing.assert_allclose(summary["object_extents_m"], [0.3, 0.2, 0.4], atol=1e-6)
    seq = np.load(tmp_path / "run" / "sequence.npz")
    np.testing.assert_allclose(
        seq["obj_trans"][[0, -1], 2], [0.2, 0.2], atol=1e-5
    )  # resting height of a 0.4 m box
    # the same mesh through the objects artifact: same BPS (library basis == default basis) => same sample
    res2 = _generate(model, tmp_path / "run2", mesh, "--objects", str(objects), "--no-video", "--inpaint")
    assert res2.exit_code == 0, res2.output
    np.testing.assert_array_equal(np.load(tmp_path / "run2" / "sequence.npz")["features"], seq["features"])


def test_generate_cli_bps_size_mismatch_is_a_clear_error(tmp_path, hash_text):
    mesh = _box_obj(tmp_path / "crate.obj", (0.3, 0.2, 0.4))
    res = _generate(_model(tmp_path, hash_text, 16), tmp_path / "run", mesh, "--no-video")
    assert res.exit_code != 0 and "expects (16, 3)" in res.output


def test_generate_cli_unknown_id_names_the_fix(tmp_path, hash_text, tiny_library):
    _, objects = tiny_library
    res = _generate(
        _model(tmp_path, hash_text, 16), tmp_path / "run", "no_such_box", "--objects", str(objects)
    )
    assert res.exit_code != 0 and "not in" in res.output
    res = _generate(_model(tmp_path, hash_text, 16), tmp_path / "run", "no_such_box")
    assert res.exit_code != 0 and "--objects" in res.output


def test_start_state_keeps_the_template_object_pose_for_the_template_object():
    world = SyntheticWindows()[0]["motion"][0, :216].astype(np.float64)
    world[3:12] = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1]], float).reshape(
        -1
    )  # a box resting upside down
    up = start_state(world, np.array([2.0, -1.0]), 0.25)
    np.testing.assert_allclose(up[:3], [2.0, -1.0, 0.25], atol=1e-6)
    np.testing.assert_allclose(up[3:12], np.eye(3).reshape(-1), atol=1e-6)
    kept = start_state(world, np.array([2.0, -1.0]), 0.25, keep_object_pose=True)
    np.testing.assert_allclose(kept[:3], [2.0, -1.0, world[2]], atol=1e-6)
    np.testing.assert_allclose(kept[3:12], world[3:12], atol=1e-6)
    np.testing.assert_allclose(kept[12:] - up[12:], 0, atol=1e-6)  # the human is placed the same way


def test_generate_without_inpainting_reports_how_far_the_model_is_from_its_conditions(
    tmp_path, hash_text, tiny_library
):
    lib, objects = tiny_library
    res = _generate(
        _model(tmp_path, hash_text, 1024),
        tmp_path / "run",
        lib.ids[0],
        "--objects",
        str(objects),
        "--no-video",
    )
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    seq = np.load(tmp_path / "run" / "sequence.npz")
    assert summary["conditions"] == "model inputs (not inpainted)"
    final = np.array([2.0, 1.0, lib[lib.ids[0]].extents[2] / 2])
    assert summary["end_error_m"] == pytest.approx(
        float(np.linalg.norm(seq["obj_trans"][-1] - final)), abs=1e-5
    )
    assert (
        summary["end_error_m"] > 1e-3
    )  # an untrained model does not meet its conditions: nothing pastes them in


def test_generate_samples_are_denoised_together_and_the_first_is_the_single_one(
    tmp_path, hash_text, tiny_library
):
    lib, objects = tiny_library
    model = _model(tmp_path, hash_text, 1024)
    one = _generate(model, tmp_path / "one", lib.ids[0], "--objects", str(objects), "--no-video")
    three = _generate(
        model, tmp_path / "three", lib.ids[0], "--objects", str(objects), "--no-video", "--samples", "3"
    )
    assert one.exit_code == 0 and three.exit_code == 0, three.output
    feats = [np.load(tmp_path / "three" / f"sample_{i:02d}" / "sequence.npz")["features"] for i in range(3)]
    single = np.load(tmp_path / "one" / "sequence.npz")["features"]
    np.testing.assert_allclose(feats[0], single, atol=1e-4)  # same noise, batch round-off only
    assert not np.allclose(feats[1], feats[0])  # different noise, different sequence
    summary = json.loads((tmp_path / "three" / "sample_02" / "summary.json").read_text())
    assert summary["sample"] == 2 and summary["samples"] == 3


def test_generate_in_bf16_is_recorded_and_stays_close(tmp_path, hash_text, tiny_library):
    lib, objects = tiny_library
    model = _model(tmp_path, hash_text, 1024)
    fp32 = _generate(model, tmp_path / "a", lib.ids[0], "--objects", str(objects), "--no-video")
    bf16 = _generate(
        model, tmp_path / "b", lib.ids[0], "--objects", str(objects), "--no-video", "--precision", "bf16"
    )
    assert fp32.exit_code == 0 and bf16.exit_code == 0, bf16.output
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["precision"] == "bf16"
    a, b = (np.load(tmp_path / d / "sequence.npz")["joints"] for d in ("a", "b"))
    assert 0 < np.abs(a - b).max() < 0.2  # autocast rounds the forwards: not identical, metres-close
    bad = _generate(model, tmp_path / "c", lib.ids[0], "--objects", str(objects), "--precision", "fp16")
    assert bad.exit_code != 0 and "--precision" in bad.output
