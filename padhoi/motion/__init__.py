"""Motion records (the canonical clip format), loaders of every motion source and the ``motions`` stage.

Names resolve lazily so importing the config class does not import torch.
"""

from padhoi._lazy import lazy_exports

__getattr__, __all__ = lazy_exports(
    __name__,
    {
        name: "padhoi.motion.record"
        for name in ("MotionRecord", "MotionRecordError", "read_records", "write_records")
    },
)
