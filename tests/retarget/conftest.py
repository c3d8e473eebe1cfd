"""Tiny synthetic fixtures for the retargeting tests: an SMPL-H-format body (boxes around each bone,
loaded through the real ``SmplxBody`` backend), a box object SDF, and a short synthetic motion."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from retarget_fixtures import build_synthetic_smplh

from padhoi.body.smplx_backend import SmplxBody

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def tiny_body() -> SmplxBody:
    return SmplxBody(build_synthetic_smplh(), "smplh")


@pytest.fixture(scope="session")
def box_sdf():
    from padhoi.objects.sdf import BoxUnionSDF

    return BoxUnionSDF(np.zeros((1, 3)), np.array([[0.2, 0.2, 0.2]]), np.eye(3)[None])
