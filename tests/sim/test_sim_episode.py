import json

import numpy as np
import pytest

from padhoi.sim.episode import EpisodeRecord, read_episode, read_episodes, write_episodes


def _episode(t: int, a: int = 32, seed: int = 0, task: str = "carry") -> EpisodeRecord:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(t, 15, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return EpisodeRecord(
        body_pos=rng.normal(size=(t, 15, 3)),
        body_quat=q,
        body_linvel=rng.normal(size=(t, 15, 3)),
        body_angvel=rng.normal(size=(t, 15, 3)),
        actions=rng.normal(size=(t, a)),
        obj_pos=rng.normal(size=(t, 3)),
        obj_quat=np.tile([1.0, 0, 0, 0], (t, 1)),
        contacts=rng.random((t, 2)) > 0.5,
        task=task,
        object_id=f"box_{seed}",
        text="A person picks up a box.",
        success=seed % 2 == 0,
        fell=seed % 3 == 0,
        seed=seed,
        figures={"return": 1.5 * seed},
        object_params={"mass_kg": 3.0, "extents": np.ones(3)},
        goal=[1.0, 2.0, 0.2],
    )


def test_episode_roundtrip_across_chunks(tmp_path):
    eps = [_episode(t, seed=i) for i, t in enumerate([5, 9, 1, 7, 3])]
    index = write_episodes(tmp_path / "roll", eps, episodes_per_chunk=2)
    assert index["episodes"] == 5 and index["frames"] == 25 and len(index["chunks"]) == 3
    back = read_episodes(tmp_path / "roll")
    assert len(back) == 5
    for a, b in zip(eps, back, strict=False):
        assert b.num_frames == a.num_frames
        np.testing.assert_allclose(b.body_pos, a.body_pos)
        np.testing.assert_array_equal(b.contacts, a.contacts)
        assert (b.success, b.fell, b.seed, b.object_id) == (a.success, a.fell, a.seed, a.object_id)
        assert b.object_params["extents"] == [1.0, 1.0, 1.0]
        np.testing.assert_allclose(b.goal, [1.0, 2.0, 0.2])
    np.testing.assert_allclose(read_episode(tmp_path / "roll", 3).actions, eps[3].actions, rtol=1e-6)
    with pytest.raises(IndexError):
        read_episode(tmp_path / "roll", 5)
    assert json.loads((tmp_path / "roll" / "index.json").read_text())["frames"] == 25


def test_two_writers_share_a_folder(tmp_path):
    write_episodes(tmp_path, [_episode(4, seed=1)], prefix="w0")
    index = write_episodes(tmp_path, [_episode(6, seed=2), _episode(2, seed=3)], prefix="w1")
    assert index["episodes"] == 3 and len(read_episodes(tmp_path)) == 3


def test_episode_shape_errors_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="contacts"):
        EpisodeRecord(**{**_episode(4).__dict__, "contacts": np.zeros((4, 3), bool)})
    with pytest.raises(ValueError, match="task"):
        EpisodeRecord(**{**_episode(4).__dict__, "task": "dance"})
    with pytest.raises(ValueError, match="action dimension"):
        write_episodes(tmp_path / "bad", [_episode(3, a=28), _episode(3, a=32)])
    with pytest.raises(FileNotFoundError):
        read_episodes("/nonexistent/folder")
