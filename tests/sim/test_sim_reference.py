import numpy as np

from padhoi.sim.observations import amp_obs_dim
from padhoi.sim.reference import ReferenceMotion


def test_deepmimic_playback_matches_the_motion_fk():
    from padhoi.motion.configuration_motion import MotionSourceConfig
    from padhoi.motion.loaders import load_source

    recs = load_source(MotionSourceConfig(name="deepmimic", kind="deepmimic", clips=("walk", "kick")))
    ref = ReferenceMotion(recs)
    for rec, clip in zip(recs, ref.clips, strict=False):
        assert np.abs(np.asarray(rec.joints) - clip.body_pos).max() < 1e-3  # hinge angles reproduce the poses
        # finite-difference velocities agree with the playback's body velocities
        fd = np.diff(clip.body_pos[:, 0], axis=0) * clip.fps
        assert np.abs(fd[5:-5] - clip.body_linvel[:-1][5:-5, 0]).mean() < 0.05
    tr = ref.amp_transitions()
    assert tr.shape[1:] == (2, amp_obs_dim(32)) and np.isfinite(tr).all()
    np.testing.assert_allclose(tr[0, 1], tr[1, 0])
    q, v = ref.sample_state(np.random.default_rng(0))
    lo, hi = ref.spec.joint_range.T
    assert q.shape == (39,) and v.shape == (38,) and ((q[7:] >= lo - 1e-9) & (q[7:] <= hi + 1e-9)).all()
    assert ref.sample_amp_transitions(np.random.default_rng(1), 7).shape == (7, 2, amp_obs_dim(32))
