"""Motion records (the canonical clip format), loaders of every motion source and the ``motions`` stage.

Names resolve lazily (PEP 562) so importing the config class does not import torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {name: "padhoi.motion.record" for name in ("MotionRecord", "MotionRecordError", "read_records", "write_records")}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'padhoi.motion' has no attribute {name!r}")
