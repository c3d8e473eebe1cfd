"""padhoi: Policy-as-Data human–object interaction engine (domain library, no orchestration)."""

import os as _os

# MuJoCo fixes its GL backend when it is first imported; padhoi renders headless (episode videos in the
# rollouts stage, `padhoi viz`), so default to EGL before any submodule can import mujoco. A caller's own
# MUJOCO_GL wins; `padhoi.viz.mujoco_render` falls back to OSMesa / a matplotlib stick figure.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
