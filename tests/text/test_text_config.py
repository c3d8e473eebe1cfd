"""The text encoder choice: 'auto' resolves to CLIP when its local weights exist, MiniLM otherwise."""

from padhoi.pipeline import load_config
from padhoi.text.configuration_text import TextEncoderConfig


def test_auto_is_clip_only_with_local_weights(tmp_path):
    assert TextEncoderConfig(kind="auto").kind == "minilm"
    assert TextEncoderConfig(kind="auto", clip_weights=str(tmp_path / "missing.bin")).kind == "minilm"
    weights = tmp_path / "open_clip_pytorch_model.bin"
    weights.write_bytes(b"stand-in: resolution reads only whether the file exists")
    cfg = TextEncoderConfig(kind="auto", clip_weights=str(weights))
    assert cfg.kind == "clip" and cfg.clip_weights == str(weights)
    assert (
        TextEncoderConfig(kind="minilm", clip_weights=str(weights)).kind == "minilm"
    )  # an explicit kind stays


def test_the_paper_profile_asks_for_clip_and_records_what_it_got(tmp_path):
    weights = tmp_path / "clip.bin"
    without = load_config("paper", [f"diffusion.text.clip_weights={tmp_path / 'none.bin'}"])
    assert without.diffusion.text.kind == "minilm"
    weights.write_bytes(b"x")
    with_weights = load_config("paper", [f"diffusion.text.clip_weights={weights}"])
    assert with_weights.diffusion.text.kind == "clip"
