"""Guidance terms: zero where the motion already obeys them, positive where it does not, and a guided step lowers
them; the sampler applies guidance only at its last steps."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from padhoi.dataset.features import sequence_to_features
from padhoi.diffusion.configuration_diffusion import GuidanceConfig
from padhoi.diffusion.guidance import TERMS, Guidance, GuidanceTerms, guided_x0
from padhoi.geometry.rotations import matrix_to_rot6d
from padhoi.objects.sdf import BoxUnionSDF

T = 10
HALF = np.array([0.2, 0.2, 0.2])
BOX = BoxUnionSDF(np.zeros((1, 3)), HALF[None], np.eye(3)[None])


def _sdf(object_id: str, points: torch.Tensor) -> torch.Tensor:
    return BOX(points)


def _window(hand_in_box: bool = False, toe_z: float = 0.02, box_z: float = 0.5) -> torch.Tensor:
    """(1, T, 220) raw features: a standing skeleton, toes at ``toe_z``, a 0.4 m box centred at x = 0.5, z = box_z,
    the left palm (joint 22) on the box's -x face (or 5 cm inside it), both hands in predicted contact."""
    joints = np.zeros((T, 24, 3))
    joints[:, :, 2] = 1.0
    joints[:, [10, 11], 2] = toe_z
    joints[:, [7, 8], 2] = toe_z + 0.06
    box = np.array([0.5, 0.0, box_z])
    joints[:, 22] = box + [-0.2 + (0.05 if hand_in_box else 0.0), 0.0, 0.0]
    joints[:, 23] = box + [0.0, -0.2, 0.0]
    rot = matrix_to_rot6d(np.tile(np.eye(3), (T, 22, 1, 1)))
    contacts = np.tile([1.0, 1.0, 0.0, 0.0], (T, 1))
    feats = sequence_to_features(joints, rot, np.tile(box, (T, 1)), np.tile(np.eye(3), (T, 1, 1)), contacts)
    return torch.as_tensor(feats, dtype=torch.float32)[None]


def _terms(raw: torch.Tensor, cfg: GuidanceConfig | None = None, points: float = 0.2) -> GuidanceTerms:
    mask = torch.zeros_like(raw, dtype=torch.bool)
    mask[:, -1, :3] = True  # the end position is a condition
    bps = torch.zeros(1, 8, 3)
    basis = torch.as_tensor(
        np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * points,
        dtype=torch.float32,
    )
    return GuidanceTerms(
        cfg or GuidanceConfig(), raw.clone(), mask, torch.tensor([T]), bps, basis, ["box"], _sdf
    )


def test_terms_are_zero_on_a_motion_that_obeys_them():
    raw = _window()
    terms = _terms(raw)
    assert terms.available == TERMS
    values = terms(raw)
    assert set(values) == set(TERMS)
    for name, v in values.items():
        assert float(v) == pytest.approx(0.0, abs=1e-8), name


@pytest.mark.parametrize(
    ("window", "term"),
    [
        (dict(hand_in_box=True), "penetration"),
        (dict(toe_z=0.15), "feet_floor"),
        (
            dict(box_z=0.1),
            "floor_object",
        ),  # a 0.4 m box centred 10 cm up: its bottom is 10 cm under the floor
    ],
)
def test_each_term_sees_its_fault_and_a_guided_step_lowers_it(window, term):
    raw = _window(**window)
    terms = _terms(raw)
    before = float(terms(raw)[term])
    assert before > 1e-4

    class Identity:
        def denormalize(self, x):
            return x

    from padhoi.diffusion.configuration_diffusion import ScheduleConfig
    from padhoi.diffusion.schedule import CosineSchedule

    cfg = GuidanceConfig(scale=1.0)
    only = cfg.model_copy(update={**{f"w_{t}": 0.0 for t in TERMS}, f"w_{term}": 1.0})
    terms = _terms(raw, only)
    schedule = CosineSchedule(ScheduleConfig(num_steps=1000))
    guide = guided_x0(only, terms, Identity(), schedule)
    t = 20
    step = float(schedule.posterior_variance[t])
    x = raw.clone()
    for _ in range(200):
        x = guided_x0(only.model_copy(update={"scale": 0.05 / step}), terms, Identity(), schedule)(x, t, 1)
    assert float(terms(x)[term]) < 0.5 * before
    assert torch.equal(guide(raw, t, only.steps + 1), raw)  # before its last steps guidance leaves x0 alone


def test_contact_pulls_a_contact_palm_to_the_surface_and_missing_inputs_drop_terms():
    raw = _window()
    raw[..., 12 + 3 * 22] -= 0.1  # left palm 10 cm off the box face while in predicted contact
    assert float(_terms(raw)(raw)["contact"]) > 1e-3
    blind = GuidanceTerms(
        GuidanceConfig(),
        raw,
        torch.zeros_like(raw, dtype=torch.bool),
        torch.tensor([T]),
        torch.zeros(1, 8, 3),
    )
    assert set(blind.available) == {"consistency", "feet_floor", "waypoint"}  # no SDF, no basis


def test_sampler_guidance_changes_only_what_the_last_steps_make(tmp_path):
    from padhoi.diffusion.configuration_diffusion import DenoiserConfig, ScheduleConfig
    from padhoi.diffusion.modeling_diffusion import HOIDenoiser
    from padhoi.diffusion.sampling import HOISampler, Normalizer

    torch.manual_seed(0)
    cfg = DenoiserConfig(
        window=T,
        d_model=32,
        num_layers=1,
        num_heads=2,
        head_dim=16,
        ff_dim=32,
        bps_hidden=16,
        bps_dim=8,
        bps_points=8,
        use_contacts=True,
        text_dim=8,
    )
    sampler = HOISampler(
        HOIDenoiser(cfg), Normalizer(np.zeros(220), np.ones(220)), ScheduleConfig(num_steps=100)
    )
    known = _window().numpy()
    mask = np.zeros_like(known, bool)
    mask[:, 0] = True
    args = (known, mask, np.zeros((1, 8, 3)), np.zeros((1, 8)))
    plain = sampler.sample(*args, steps=5, seed=3)
    again = sampler.sample(*args, steps=5, seed=3, guidance=None)
    guided = sampler.sample(
        *args, steps=5, seed=3, guidance=Guidance(GuidanceConfig(), np.zeros((8, 3)), ["box"], _sdf)
    )
    assert np.array_equal(plain, again) and not np.allclose(plain, guided)
