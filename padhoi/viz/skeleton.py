"""Matplotlib 3D stick-figure rendering of motion records (headless, Agg)."""

from __future__ import annotations

import numpy as np

from padhoi.body.constants import HUMANOID_PARENTS, SMPL_PARENTS
from padhoi.geometry import rotations as rot

_LEFT_COLOR, _RIGHT_COLOR, _MID_COLOR = "tab:blue", "tab:red", "0.2"
_BOX_EDGES = [(0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (2, 6), (3, 7)]


def side_colors(skeleton: str) -> list[str]:
    """One matplotlib colour per joint of ``skeleton`` (``humanoid15`` | ``smpl22``): left, right or middle."""
    if skeleton == "humanoid15":
        from padhoi.body.constants import HUMANOID_BODY_NAMES as names
    else:
        from padhoi.body.constants import SMPL_JOINT_NAMES as names
    return [
        _LEFT_COLOR
        if n.startswith(("l_", "left"))
        else _RIGHT_COLOR
        if n.startswith(("r_", "right"))
        else _MID_COLOR
        for n in names
    ]


def box_corners(center: np.ndarray, quat: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """``(8, 3)`` world corners of an oriented box (corner k has signs from the bits of k: x=bit2, y=bit1, z=bit0)."""
    signs = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], dtype=np.float64) * 2 - 1
    local = signs * np.asarray(half_extents, dtype=np.float64)
    return rot.quat_rotate(np.broadcast_to(np.asarray(quat, np.float64), (8, 4)), local) + np.asarray(
        center, np.float64
    )


def render_skeleton_frames(
    joints: np.ndarray,
    skeleton: str = "smpl22",
    obj_trans: np.ndarray | None = None,
    obj_rot: np.ndarray | None = None,
    obj_half_extents: np.ndarray | None = None,
    contacts: np.ndarray | None = None,
    title: str = "",
    size_px: int = 480,
    follow: bool = True,
    view: tuple[float, float] = (20.0, -60.0),
) -> list[np.ndarray]:
    """Render ``joints (T, J, 3)`` (Z-up world, m) as stick figures -> list of ``(H, W, 3)`` uint8 frames.

    Left side blue, right red; optional object box (``obj_trans (T,3)``, ``obj_rot (T,4)`` wxyz,
    ``obj_half_extents (3,)``), or several (``(M,T,3)``, ``(M,T,4)``, ``(M,3)``); hand joints turn green when
    ``contacts (T, 2)`` is set.
    ``follow`` keeps a 2.4 m cube centred on the pelvis; otherwise the whole clip is framed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = np.asarray(joints, dtype=np.float64)
    t, j = joints.shape[:2]
    parents = SMPL_PARENTS[:j] if skeleton == "smpl22" else HUMANOID_PARENTS
    colors = side_colors(skeleton)
    dpi = 100
    fig = plt.figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
    ax = fig.add_subplot(111, projection="3d")
    ax.view_init(elev=view[0], azim=view[1])
    lines = [ax.plot([], [], [], color=colors[c], lw=2.5)[0] for c in range(1, j)]
    pts = ax.scatter([], [], [], s=8, c="k")
    boxes = []  # (trans (T,3), rot (T,4), half extents (3,), edge lines) per object
    if obj_trans is not None:
        many = np.ndim(obj_trans) == 3
        for tr, quat, half in zip(
            *(
                (a if many else [a])
                for a in (np.asarray(obj_trans), np.asarray(obj_rot), np.asarray(obj_half_extents))
            ),
            strict=True,
        ):
            lines_o = [ax.plot([], [], [], color="tab:orange", lw=1.5)[0] for _ in _BOX_EDGES]
            boxes.append((tr, quat, half, lines_o))
    hands = (22, 23) if skeleton == "smpl22" and j == 24 else (8, 5) if skeleton == "humanoid15" else None
    hand_pts = ax.scatter([], [], [], s=40, c="tab:green") if contacts is not None and hands else None
    framed = np.concatenate([joints.reshape(-1, 3), *(np.asarray(b[0]).reshape(-1, 3) for b in boxes)])
    lo_all, hi_all = framed.min(0), framed.max(0)  # the fixed camera frames the person and every object
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    frames = []
    for k in range(t):
        jk = joints[k]
        for c in range(1, j):
            p = parents[c]
            lines[c - 1].set_data_3d([jk[p, 0], jk[c, 0]], [jk[p, 1], jk[c, 1]], [jk[p, 2], jk[c, 2]])
        pts._offsets3d = (jk[:, 0], jk[:, 1], jk[:, 2])
        for tr, quat, half, box_lines in boxes:
            corners = box_corners(tr[k], quat[k], half)
            for line, (a, b) in zip(box_lines, _BOX_EDGES, strict=False):
                line.set_data_3d(
                    [corners[a, 0], corners[b, 0]],
                    [corners[a, 1], corners[b, 1]],
                    [corners[a, 2], corners[b, 2]],
                )
        if hand_pts is not None:
            on = [h for h, c in zip(hands, contacts[k], strict=False) if c]
            hand_pts._offsets3d = (jk[on, 0], jk[on, 1], jk[on, 2])
        if follow:
            c0 = jk[0]
            ax.set_xlim(c0[0] - 1.2, c0[0] + 1.2)
            ax.set_ylim(c0[1] - 1.2, c0[1] + 1.2)
            ax.set_zlim(0.0, 2.4)
        else:
            span = float((hi_all - lo_all)[:2].max()) / 2 + 0.2  # one xy scale; z only as tall as needed
            mid = (hi_all + lo_all) / 2
            top = max(2.0, float(hi_all[2]) + 0.2)
            ax.set_xlim(mid[0] - span, mid[0] + span)
            ax.set_ylim(mid[1] - span, mid[1] + span)
            ax.set_zlim(0.0, top)
            ax.set_box_aspect((2 * span, 2 * span, top))
        ax.set_title(f"{title}  frame {k}/{t}", fontsize=8)
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        frames.append(buf)
    plt.close(fig)
    return frames


def record_frames(
    rec,
    obj_half_extents: np.ndarray | None = None,
    stride: int = 1,
    max_frames: int | None = None,
    size_px: int = 480,
    body_model=None,
) -> list[np.ndarray]:
    """Frames of a ``MotionRecord`` (joints from the record, or FK with ``body_model`` / the humanoid)."""
    joints = rec.joints if rec.joints is not None else rec.fk_joints(body_model)
    sl = slice(0, max_frames, stride)
    has_obj = rec.obj_trans is not None and obj_half_extents is not None
    return render_skeleton_frames(
        joints[sl],
        rec.skeleton,
        obj_trans=rec.obj_trans[sl] if has_obj else None,
        obj_rot=rec.obj_rot[sl] if has_obj else None,
        obj_half_extents=obj_half_extents,
        contacts=rec.contacts[sl] if rec.contacts is not None else None,
        title=rec.name,
        size_px=size_px,
    )


__all__ = ["render_skeleton_frames", "record_frames", "box_corners"]
