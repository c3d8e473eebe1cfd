import numpy as np
from diffusion_fixtures import tiny_config

from padhoi.diffusion.evaluation import aggregate, evaluate_dataset, results_markdown, score_window
from padhoi.diffusion.train import load_trained, train_diffusion


def box_sdf(oid, p):
    q = np.abs(p) - 0.15
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)


def test_score_window_perfect_prediction(synthetic_dataset):
    item = synthetic_dataset[1]
    gt = item["motion"][:, :216]
    s = score_window(gt, gt, item["cond_mask"][:, :216], item["length"], "obj0", box_sdf)
    for k in ("T_s", "T_e", "T_xy", "MPJPE", "hand_JPE", "T_root", "T_obj", "O_obj"):
        assert abs(s.values[k]) < 1e-4, k
    assert s.contact.false_positive == 0 and s.contact.false_negative == 0


def test_evaluate_dataset_table(tmp_path, synthetic_dataset, hash_text):
    train_diffusion(tiny_config(steps=10), synthetic_dataset, tmp_path / "m", hash_text)
    trained = load_trained(tmp_path / "m", device="cpu")
    trained.text._encoder = hash_text.encoder
    scores = evaluate_dataset(
        trained, synthetic_dataset, box_sdf, "ddim", 3, seed=0, batch_size=8, max_windows=10
    )
    assert len(scores) == 10
    agg = aggregate(scores)
    # conditions are model inputs: a 10-step model misses its start and end, and the table says by how much
    assert agg["windows"] == 10 and agg["T_s"] > 1e-2 and agg["T_e"] > 1e-2
    again = aggregate(
        evaluate_dataset(trained, synthetic_dataset, box_sdf, "ddim", 3, seed=0, batch_size=8, max_windows=10)
    )
    assert again["MPJPE"] == agg["MPJPE"]  # fixed seed => reproducible
    pasted = aggregate(
        evaluate_dataset(
            trained, synthetic_dataset, box_sdf, "ddim", 3, seed=0, batch_size=8, max_windows=10, inpaint=True
        )
    )
    assert pasted["T_s"] < 1e-3 and pasted["T_e"] < 1e-3  # inpainted: 0 by construction, not a measurement
    md = results_markdown({"seen": agg, "unseen": aggregate([])})
    assert "| seen | 10 |" in md and "MPJPE" in md and "| unseen | 0 |" in md
