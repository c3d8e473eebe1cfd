"""Issue 16 item 6: multi-object long-horizon plans (box → platform → chair), segment by segment."""

import json

import numpy as np
import pytest
from diffusion_fixtures import stand_in_denoiser_config
from test_diffusion_cli import PROMPT, _box_obj, _model, tiny_library  # noqa: F401 -- the module fixture
from typer.testing import CliRunner

import padhoi.diffusion.plan as P
from padhoi.dataset.features import FEATURE_DIM, HUMAN, OBJ_ROT, OBJ_TRANS
from padhoi.diffusion.cli import app
from padhoi.diffusion.long_horizon import generate_long_horizon_batch

W, O = 32, 10  # noqa: E741 -- window, overlap


class NoiseSampler:
    """Stands in for HOISampler: known entries where inpainted, seeded noise elsewhere (a moving, jumpy person)."""

    def __init__(self) -> None:
        self.cfg = stand_in_denoiser_config(W)
        self.bps_seen: list[np.ndarray] = []

    def sample(self, known, mask, bps, text, lengths, seed=0, inpaint=None, **kw):
        self.bps_seen.append(np.asarray(bps[0]).copy())
        rng = np.random.default_rng(seed)
        noise = known[:, :1] + 0.05 * rng.standard_normal(known.shape).astype(np.float32)
        return np.where(inpaint, known, noise).astype(np.float32)  # only hard-inpainted entries are met


def _start(xy=(1.0, 0.0), z=0.15) -> np.ndarray:
    s = np.zeros(FEATURE_DIM, np.float32)
    s[84:216] = np.tile([1, 0, 0, 0, 1, 0], 22)
    s[OBJ_TRANS] = [xy[0], xy[1], z]
    s[OBJ_ROT] = np.eye(3).reshape(-1)
    s[12:84] = np.tile([0.0, 0.0, 0.9], 24) + 0.01 * np.arange(72)
    return s


def _objects(k: int) -> list[P.PlacedObject]:
    return [
        P.PlacedObject(f"obj{i}", np.full((4, 3), float(i)), np.array([0.3, 0.3, 0.3 + i]), 0.15 + i / 2)
        for i in range(k)
    ]


def _spec(*segments: dict) -> P.PlanSpec:
    return P.PlanSpec.model_validate({"segments": list(segments)})


BOX = {"object": "obj0", "text": "carry", "frames": 60, "waypoints": [[1.0, 0.0], [1.5, 0.5], [2.0, 0.0]]}
PLATFORM = {"object": "obj1", "text": "climb", "frames": 50, "waypoints": [[4.0, 1.0]], "yaw_deg": 90.0}


def test_one_segment_is_exactly_the_long_horizon_generator():
    spec = _spec(BOX)
    res = P.generate_plan(
        NoiseSampler(), lambda t: np.zeros((1, 4)), spec, _objects(1), _start(), 2, O, seed=3, inpaint=True
    )
    plan = P.segment_plan(spec.segments[0], _objects(1)[0], _start(), 60, 0.15)
    ref = generate_long_horizon_batch(
        NoiseSampler(), lambda t: np.zeros((1, 4)), plan, 2, O, seed=3, inpaint=True
    )
    for r, q in zip(res, ref, strict=True):
        np.testing.assert_array_equal(r.features, q.features)
        assert r.window_starts == q.starts and r.seams["seam_max"] == q.boundary_jump
        assert r.segment_seam_jumps == [] and r.raw_seam_max == q.raw_boundary_jump


def test_two_segments_continue_the_person_and_place_every_object(monkeypatch):
    calls = []

    def spy(*args, **kw):
        calls.append(kw.get("lead_in"))
        return generate_long_horizon_batch(*args, **kw)

    monkeypatch.setattr(P, "generate_long_horizon_batch", spy)
    sampler = NoiseSampler()
    spec = _spec(BOX, PLATFORM)
    objs = _objects(2)
    (res,) = P.generate_plan(
        sampler, lambda t: np.zeros((1, 4)), spec, objs, _start(), 1, O, seed=0, inpaint=True
    )
    n = 110
    assert res.features.shape == (n, FEATURE_DIM) and res.segment_offsets == [0, 60]
    assert list(np.bincount(res.segment_index)) == [60, 50]
    # segment 1 is led in by the last O frames of segment 0: the same person, the platform at rest
    lead = calls[1][0]
    assert calls[0] is None and lead.shape == (O, FEATURE_DIM)
    np.testing.assert_array_equal(lead[:, HUMAN], res.features[60 - O : 60, HUMAN])
    np.testing.assert_allclose(lead[:, OBJ_TRANS], np.tile([4.0, 1.0, 0.65], (O, 1)), atol=1e-6)
    yaw90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float).reshape(-1)
    np.testing.assert_allclose(lead[:, OBJ_ROT], np.tile(yaw90, (O, 1)), atol=1e-6)
    # each segment's windows see its own object's BPS
    assert {float(b[0, 0]) for b in sampler.bps_seen} == {0.0, 1.0}
    # the platform rests at its place before its segment; the box stays where segment 0 left it
    np.testing.assert_allclose(res.objects_trans[1, :60], np.tile([4.0, 1.0, 0.65], (60, 1)), atol=1e-6)
    np.testing.assert_allclose(res.objects_trans[0, 60:], np.tile(res.features[59, OBJ_TRANS], (50, 1)))
    np.testing.assert_allclose(res.objects_trans[0, :60], res.features[:60, OBJ_TRANS])
    np.testing.assert_allclose(res.objects_trans[1, 60:], res.features[60:, OBJ_TRANS])
    np.testing.assert_allclose(
        res.objects_trans[0, -1, :2], [2.0, 0.0], atol=1e-6
    )  # the box reached its goal
    # window starts of segment 1 begin at its lead-in; the segment seam is one of the measured seams
    assert 60 - O in res.window_starts
    jumps = res.seams["jumps"]
    assert res.segment_seam_jumps == [pytest.approx(float(jumps[59]))]
    assert res.seams["seam_max"] >= res.segment_seam_jumps[0] > 0  # the noise sampler does jump
    assert [f["frames"] for f in res.segment_figures] == [[0, 60], [60, 110]]
    assert max(f["end_error_m"] for f in res.segment_figures) < 1e-5  # inpainted ends are met


def test_a_one_waypoint_object_stays_put_even_without_inpainting():
    spec = _spec(BOX, PLATFORM)
    (res,) = P.generate_plan(NoiseSampler(), lambda t: np.zeros((1, 4)), spec, _objects(2), _start(), 1, O)
    np.testing.assert_allclose(res.objects_trans[1], np.tile([4.0, 1.0, 0.65], (110, 1)), atol=1e-6)
    yaw90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
    np.testing.assert_allclose(res.objects_rot[1], np.broadcast_to(yaw90, (110, 3, 3)), atol=1e-6)
    box_end = np.linalg.norm(res.objects_trans[0, 59, :2] - [2.0, 0.0])
    assert box_end > 1e-3  # the moving box's end is a model input only: the noise sampler misses it


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ('[[segments]]\nobject = "a"\ntext = "t"\nframes = 1\nwaypoints = [[0, 0]]\n', "segments.0.frames"),
        ('[[segments]]\nobject = "a"\ntext = "t"\nframes = 9\nwaypoints = []\n', "segments.0.waypoints"),
        (
            '[[segments]]\nobject = "a"\ntext = "t"\nframes = 9\nwaypoints = [[0, 0]]\nspeed = 2\n',
            "segments.0.speed",
        ),
        (
            '[[segments]]\nobject = "a"\ntext = "t"\nframes = 9\nwaypoints = [[0, 1e9]]\n',
            "segments.0.waypoints",
        ),
        ("segments = []\n", "segments"),
        ("[[segments]\n", "not valid TOML"),
    ],
)
def test_a_bad_plan_file_names_the_field(tmp_path, body, field):
    path = tmp_path / "plan.toml"
    path.write_text(body)
    with pytest.raises(ValueError, match="plan file") as err:
        P.load_plan(path)
    assert field in str(err.value) and "\n" not in str(err.value)


def test_generate_cli_runs_a_two_object_plan_with_one_video(tmp_path, hash_text, tiny_library):  # noqa: F811
    lib, objects = tiny_library
    mesh = _box_obj(tmp_path / "crate.obj", (0.6, 0.6, 0.4))
    plan = tmp_path / "plan.toml"
    plan.write_text(
        f'[[segments]]\nobject = "{lib.ids[0]}"\ntext = "{PROMPT}"\nframes = 50\nwaypoints = [[1, 0], [2, 0.5]]\n\n'
        f'[[segments]]\nobject = "{mesh}"\ntext = "{PROMPT}"\nframes = 40\nwaypoints = [[3, 1]]\n'
    )
    model = _model(tmp_path, hash_text, 1024)
    args = ["generate", "--plan", str(plan), "--out", str(tmp_path / "run"), "--model", str(model)]
    args += ["--objects", str(objects), "--steps", "2", "--device", "cpu", "--video-stride", "9", "--inpaint"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    seq = np.load(tmp_path / "run" / "sequence.npz")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert seq["joints"].shape == (90, 24, 3) and seq["objects_trans"].shape == (2, 90, 3)
    assert list(seq["object_ids"]) == [lib.ids[0], "crate"] and summary["objects"] == [lib.ids[0], "crate"]
    np.testing.assert_allclose(seq["objects_trans"][1], np.tile([3, 1, 0.2], (90, 1)), atol=1e-5)  # stays put
    assert summary["max_joint_jump_at_segment_seams_m"] == pytest.approx(
        float(seq["per_frame_jump"][49]), abs=1e-6
    )
    assert [s["frames"] for s in summary["segments"]] == [[0, 50], [50, 90]]
    import imageio.v2 as imageio

    assert imageio.get_reader(tmp_path / "run" / "video.mp4").count_frames() == 11  # 0, 9, ..., 81 and 89
    bad = CliRunner().invoke(app, [*args, "--object", lib.ids[0]])
    assert bad.exit_code != 0 and "drop --object" in bad.output


def test_generate_cli_names_the_bad_field_of_a_plan_file(tmp_path, hash_text):
    plan = tmp_path / "plan.toml"
    plan.write_text('[[segments]]\nobject = "box_000"\ntext = "carry"\nframes = 0\nwaypoints = [[1, 0]]\n')
    model = _model(tmp_path, hash_text, 16)
    res = CliRunner().invoke(
        app, ["generate", "--plan", str(plan), "--out", str(tmp_path / "o"), "--model", str(model)]
    )
    assert res.exit_code != 0 and "segments.0.frames" in res.output and not (tmp_path / "o").exists()
    missing = CliRunner().invoke(app, ["generate", "--out", str(tmp_path / "o"), "--model", str(model)])
    assert missing.exit_code != 0 and "--plan" in missing.output and "--object" in missing.output
