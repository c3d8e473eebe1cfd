"""Motion records (the canonical clip format), loaders of every motion source and the ``motions`` stage."""

from padhoi.motion.record import MotionRecord, MotionRecordError, read_records, write_records

__all__ = ["MotionRecord", "MotionRecordError", "read_records", "write_records"]
