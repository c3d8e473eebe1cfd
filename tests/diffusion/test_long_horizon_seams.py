"""Long-horizon stitching with oracle denoisers (issue 8): the window bookkeeping (canonical frame of each
window, which overlap entries are injected, overlap indices, which window's frames are kept) must reproduce a
known smooth world trajectory exactly, and the seam blend must remove a model-side jump at the seam."""

import numpy as np
import pytest
import torch
from diffusion_fixtures import stand_in_denoiser_config

from padhoi.dataset.features import (
    FEATURE_DIM,
    JOINTS,
    OBJ_XY,
    canonical_transform,
    sequence_to_features,
    to_canonical,
)
from padhoi.diffusion.configuration_diffusion import ScheduleConfig
from padhoi.diffusion.long_horizon import (
    LongHorizonPlan,
    blend_seam,
    generate_long_horizon,
    joint_jumps,
    seam_transitions,
    window_starts,
)
from padhoi.diffusion.sampling import HOISampler, Normalizer
from padhoi.geometry.rotations import matrix_to_rot6d, yaw_matrix

WINDOW, OVERLAP, FRAMES = 32, 4, 88  # starts 0, 28, 56 -> 3 windows of 32 frames


def world_trajectory(frames: int, curved: bool) -> np.ndarray:
    """A person walking (turning when ``curved``) with the object carried in front, slowly lifted: ``(T, 216)``.
    Every frame's canonical view differs (object height and pelvis bob change over time)."""
    t = np.arange(frames, dtype=np.float64)
    yaw = 0.7 + (0.02 * t if curved else 0.0 * t)  # heading (rad); 0.6 rad/s turn when curved
    speed = 1.0 / 30.0  # m per frame
    pelvis = np.zeros((frames, 3))
    pelvis[:, 0] = 0.3 + np.cumsum(speed * np.cos(yaw)) - speed * np.cos(yaw[0])
    pelvis[:, 1] = -0.2 + np.cumsum(speed * np.sin(yaw)) - speed * np.sin(yaw[0])
    pelvis[:, 2] = 0.9 + (0.02 * np.sin(t / 7.0) if curved else 0.001 * t)
    rng = np.random.default_rng(3)
    rest = rng.normal(scale=0.25, size=(24, 3))
    rest[0] = 0.0
    rot = yaw_matrix(yaw)  # (T, 3, 3)
    joints = pelvis[:, None, :] + np.einsum("tij,kj->tki", rot, rest)
    rot6d = np.broadcast_to(matrix_to_rot6d(rot)[:, None, :], (frames, 22, 6)).copy()
    fwd = rot[:, :, 0]
    obj_t = pelvis + 0.45 * fwd
    obj_t[:, 2] = 0.3 + 0.5 * t / frames  # lifted linearly
    return sequence_to_features(joints, rot6d, obj_t, rot.copy())


class OracleDenoiser(torch.nn.Module):
    """x0 'prediction' = the true window of ``world`` seen in the canonical frame the sampler was given.

    It recovers the window start by matching the given (masked) entries against every candidate start, so it
    is right only if the long-horizon code canonicalises and injects the overlap exactly like the world
    trajectory; ``bias`` adds a constant canonical-frame offset to every frame (a model whose free frames do
    not continue the injected overlap)."""

    def __init__(
        self,
        world: np.ndarray,
        normalizer: Normalizer,
        window: int,
        bias: np.ndarray | None = None,
        starts: list[int] | None = None,
    ) -> None:
        super().__init__()
        self.cfg = stand_in_denoiser_config(window)
        self.dummy = torch.nn.Parameter(torch.zeros(1))
        self.normalizer = normalizer
        n, w = len(world), window
        pad = np.concatenate([world, np.repeat(world[-1:], w, 0)], 0)
        self.candidates = np.stack(
            [to_canonical(pad[s : s + w], canonical_transform(pad[s : s + 1])) for s in range(n)]
        )
        self.bias = np.zeros(FEATURE_DIM) if bias is None else bias
        self.starts_seen: list[int] = []
        self.masks_seen: list[np.ndarray] = []  # condition mask (W, D) of each window
        self.starts = (
            starts  # biased mode: the conditions no longer lie on the trajectory; take windows in call order
        )

    def forward(self, x_t, t, cond, mask, bps, text, lengths=None):
        if self.starts is not None:
            if int(t[0]) == self.max_step or not self.starts_seen:  # a new window's first denoising step
                self.starts_seen.append(self.starts[len(self.starts_seen)])
            s = self.starts_seen[-1]
        else:
            given = mask[0].numpy()
            known = self.normalizer.denormalize(cond[0].double().numpy())
            err = np.abs(np.where(given, self.candidates - known, 0.0)).max(axis=(1, 2))
            s = int(err.argmin())
            assert err[s] < 1e-4, f"no window of the trajectory matches the conditions (best {err[s]:.3g})"
            if not self.starts_seen or self.starts_seen[-1] != s:
                self.starts_seen.append(s)
                self.masks_seen.append(given)
        x0 = self.candidates[s] + self.bias
        return torch.as_tensor(self.normalizer.normalize(x0), dtype=x_t.dtype)[None].expand_as(x_t).clone()


def plan_from(world: np.ndarray) -> LongHorizonPlan:
    n = len(world)
    frames = np.arange(1, n - 1)  # object xy at every inner frame: the dense path is the trajectory's own
    return LongHorizonPlan(
        frames=n,
        start_frame=world[0],
        waypoint_frames=frames,
        waypoint_xy=world[frames][:, OBJ_XY],
        final_object_xyz=world[-1, :3],
        texts=["a"],
        bps=np.zeros((4, 3)),
    )


STEPS = 20  # diffusion steps of the oracle's schedule


def oracle_sampler(world, bias=None):
    norm = Normalizer(np.zeros(FEATURE_DIM), np.ones(FEATURE_DIM))
    model = OracleDenoiser(
        world, norm, WINDOW, bias, None if bias is None else window_starts(len(world), WINDOW, OVERLAP)
    )
    model.max_step = STEPS - 1
    return HOISampler(model, norm, ScheduleConfig(num_steps=STEPS)), model


def text_embed(prompts):
    return np.zeros((len(prompts), 384), np.float32)


@pytest.mark.parametrize("curved", [False, True])
@pytest.mark.parametrize("method", ["ddim", "ddpm"])
def test_oracle_trajectory_is_reproduced_exactly(curved, method):
    world = world_trajectory(FRAMES, curved)
    sampler, model = oracle_sampler(world)
    res = generate_long_horizon(
        sampler, text_embed, plan_from(world), overlap=OVERLAP, method=method, steps=5, blend_frames=0
    )
    assert res.starts == window_starts(FRAMES, WINDOW, OVERLAP) == [0, 28, 56]
    assert model.starts_seen == res.starts  # each window was canonicalised at its own first frame
    for k, m in enumerate(
        model.masks_seen
    ):  # the whole state (object + human) of every overlap frame is injected
        given = 1 if k == 0 else OVERLAP
        assert m[:given, :FEATURE_DIM].all() and not m[given:, 3:FEATURE_DIM].any()
    np.testing.assert_allclose(res.features, world, atol=1e-5)
    true = joint_jumps(world)
    np.testing.assert_allclose(res.per_frame_jump, true, atol=1e-5)
    seams = seam_transitions(res.starts, OVERLAP, FRAMES)
    assert seams == [31, 59]  # last injected frame -> first generated frame
    assert res.boundary_jump == pytest.approx(true[seams].max(), abs=1e-5)


def test_oracle_straight_walk_survives_the_seam_blend():
    """Constant velocity: the blend's continuation of the previous window equals the truth, so it changes nothing."""
    world = world_trajectory(FRAMES, curved=False)
    sampler, _ = oracle_sampler(world)
    res = generate_long_horizon(
        sampler, text_embed, plan_from(world), overlap=OVERLAP, steps=5, blend_frames=8
    )
    np.testing.assert_allclose(res.features, world, atol=1e-5)
    assert res.raw_boundary_jump == pytest.approx(res.boundary_jump, abs=1e-5)


def test_biased_model_jumps_at_the_seam_and_the_blend_removes_it():
    world = world_trajectory(FRAMES, curved=True)
    bias = np.zeros(FEATURE_DIM)
    bias[JOINTS] = np.tile(
        [0.3, -0.2, 0.0], 24
    )  # every generated frame 0.36 m off the truth, canonical frame
    bias[0:3] = [0.3, -0.2, 0.0]
    plan = plan_from(world)
    plan.waypoint_frames, plan.waypoint_xy = np.zeros(0, int), np.zeros((0, 2))  # the path no longer matches
    raw = generate_long_horizon(
        oracle_sampler(world, bias)[0],
        text_embed,
        plan,
        overlap=OVERLAP,
        steps=5,
        blend_frames=0,
        boundaries="fixed",
    )  # the oracle knows the fixed-stride starts
    step = joint_jumps(world).max()
    assert raw.boundary_jump > 0.3  # hard-injected overlap, biased free frames: a visible jump
    blended = generate_long_horizon(
        oracle_sampler(world, bias)[0],
        text_embed,
        plan,
        overlap=OVERLAP,
        steps=5,
        blend_frames=10,
        boundaries="fixed",
    )
    assert blended.raw_boundary_jump == pytest.approx(raw.boundary_jump, abs=1e-6)
    assert blended.boundary_jump < 3 * step  # spread over 10 frames: the seam is an ordinary frame step
    assert blended.blend_zone_max < 3 * step and raw.blend_zone_max == pytest.approx(raw.boundary_jump)
    zone = [t + i for t in seam_transitions(blended.starts, OVERLAP, FRAMES) for i in range(10)]
    assert blended.blend_zone_max == pytest.approx(blended.per_frame_jump[zone].max())
    np.testing.assert_allclose(
        blended.features[:WINDOW], raw.features[:WINDOW], atol=1e-6
    )  # window 0 untouched
    for s in blended.starts[1:]:  # injected frames stay bit-exact; far from the seam the window is its own
        np.testing.assert_allclose(
            blended.features[s : s + OVERLAP], raw.features[s : s + OVERLAP], atol=1e-6
        )
        np.testing.assert_allclose(
            blended.features[s + OVERLAP + 10 : s + WINDOW],
            raw.features[s + OVERLAP + 10 : s + WINDOW],
            atol=1e-6,
        )


def test_blend_seam_continues_the_previous_velocity():
    rng = np.random.default_rng(0)
    w = np.cumsum(rng.normal(scale=0.01, size=(30, FEATURE_DIM)), 0)
    w[6:] += 0.5  # a jump after 6 injected frames
    out = blend_seam(w, given=6, frames=8)
    np.testing.assert_array_equal(out[:6], w[:6])
    np.testing.assert_allclose(
        out[6], 2 * w[5] - w[4], atol=1e-12
    )  # first free frame = constant-velocity step
    np.testing.assert_allclose(out[14:], w[14:], atol=1e-12)  # correction has faded out
    assert np.abs(np.diff(out, axis=0)).max() < 0.15  # no frame step carries the 0.5 jump
    np.testing.assert_array_equal(blend_seam(w, given=6, frames=0), w)
