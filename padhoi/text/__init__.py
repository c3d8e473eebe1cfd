"""Text conditioning: encoders (MiniLM default, optional CLIP) and a per-prompt embedding cache."""

from padhoi.text.configuration_text import TextEncoderConfig
from padhoi.text.encoders import (
    CachedTextEncoder,
    MiniLMTextEncoder,
    OpenCLIPTextEncoder,
    TextEncoder,
    build_text_encoder,
    prompt_key,
)

__all__ = [
    "CachedTextEncoder",
    "MiniLMTextEncoder",
    "OpenCLIPTextEncoder",
    "TextEncoder",
    "TextEncoderConfig",
    "build_text_encoder",
    "prompt_key",
]
