"""What every motion-source loader shares: the frame rate the installed sources are recorded at (``TARGET_FPS``,
30 frames/s) and where the installed packages keep their motion data (``pybullet_data``'s DeepMimic clips,
``holosoma_retargeting``'s ``demo_data`` and large-box mesh).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from padhoi.motion.record import MotionRecordError

TARGET_FPS = 30.0


def _package_dir(name: str) -> Path:
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        raise MotionRecordError(
            f"package {name!r} is not installed; install it (see README) or set the source path"
        )
    return Path(list(spec.submodule_search_locations)[0])


def deepmimic_default_dir() -> Path:
    return _package_dir("pybullet_data") / "data" / "motions"


def holosoma_demo_dir() -> Path:
    return _package_dir("holosoma_retargeting") / "demo_data"


def holosoma_largebox_mesh() -> Path:
    return _package_dir("holosoma_retargeting") / "models" / "largebox" / "largebox.obj"
