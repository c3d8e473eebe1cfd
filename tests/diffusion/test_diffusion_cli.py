import json

import numpy as np
from typer.testing import CliRunner

from diffusion_fixtures import tiny_config
from padhoi.diffusion.cli import app, parse_waypoints
from padhoi.diffusion.train import train_diffusion


def test_parse_waypoints():
    np.testing.assert_allclose(parse_waypoints("1,2; 3.5,-1"), [[1, 2], [3.5, -1]])


def test_generate_cli_writes_sequence(tmp_path, synthetic_dataset, hash_text):
    model = tmp_path / "m"
    train_diffusion(tiny_config(steps=5), synthetic_dataset, model, hash_text)
    hash_text.save(model / "text_cache.npz")
    # pre-cache the prompt so no text model loads (the CLI reads the artifact's cache)
    hash_text.encode(["carry the box"])
    hash_text.save(model / "text_cache.npz")
    objects = tmp_path / "objects"
    objects.mkdir()
    (objects / "catalog.json").write_text(json.dumps([{"object_id": "box0", "family": "box", "split": "seen",
                                                        "extents": [0.3, 0.3, 0.3]}]))
    np.save(objects / "bps.npy", np.zeros((1, 16, 3), np.float32))
    res = CliRunner().invoke(app, ["generate", "--object", "box0", "--objects", str(objects), "--text", "carry the box",
                                   "--waypoints", "1,0;2,1", "--frames", "70", "--out", str(tmp_path / "run"),
                                   "--model", str(model), "--steps", "3", "--device", "cpu", "--no-video"])
    assert res.exit_code == 0, res.output
    seq = np.load(tmp_path / "run" / "sequence.npz")
    assert seq["joints"].shape == (70, 24, 3) and seq["local_rot"].shape == (70, 21, 4)
    np.testing.assert_allclose(seq["obj_trans"][0], [1, 0, 0.15], atol=1e-5)
    np.testing.assert_allclose(seq["obj_trans"][-1], [2, 1, 0.15], atol=1e-5)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["windows"] == 3
