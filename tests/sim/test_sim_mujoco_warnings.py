"""MuJoCo warnings go to padhoi's logger, never to a stray MUJOCO_LOG.TXT in the working folder."""

from __future__ import annotations

import logging

import mujoco
import numpy as np

import padhoi.sim.scene  # noqa: F401  (installs the handler)


def test_an_unstable_step_is_logged_not_written_to_the_working_folder(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    d = mujoco.MjData(m)
    d.qpos[0] = np.nan
    with caplog.at_level(logging.WARNING, logger="padhoi.sim.mujoco"):
        mujoco.mj_step(m, d)
    assert d.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number >= 1  # MuJoCo still counts it (episode figures)
    assert any("MuJoCo: Nan, Inf or huge value in QPOS" in r.getMessage() for r in caplog.records)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
