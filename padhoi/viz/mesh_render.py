"""Body-mesh renders of any motion record (``padhoi viz record``): the skinned body of the project's body backend
(anny by default, SMPL-X when configured) with the object's mesh, rendered offscreen by MuJoCo (EGL/OSMesa, see
``padhoi.viz.mujoco_render.gl_backend``) from one fixed world camera that frames the whole clip, with hand-contact
markers and a frame counter drawn on every frame.

**Sources**: :mod:`padhoi.viz.render_sources` turns a record artifact, a record file, a shards episode or a
``padhoi generate`` output into one :class:`padhoi.motion.record.MotionRecord` plus its object tracks and meshes.

**Frames.** Z-up world, metres, seconds; quaternions wxyz; contacts ``[left, right]`` hand.

**Body.** SMPL-22 records with rotations are posed and skinned by the body layer
(``padhoi.retarget.body_utils.forward_at_pelvis``: pelvis joint at ``root_trans``, ``BodyModel.skin``), with the
record's ``betas`` when their size fits the model, else the model's mean shape. Records without rotations
(joints only) and ``humanoid15`` records are drawn as a capsule skeleton of their joints instead.

**How a frame is drawn.** One ``MjModel`` (built with ``MjSpec``) holds a checker floor, a sky gradient, a
shadow-casting directional light, the body mesh on a mocap body at the world origin and each object's mesh on its
own mocap body. Per frame the skinned vertices (world, m) are written into ``model.mesh_vert`` expressed in the mesh
geom's frame (MuJoCo recentres a mesh when it compiles it), their normals into ``model.mesh_normal``, and the mesh is
re-uploaded to the GL context with ``mujoco.mjr_uploadMesh``; objects move by their mocap pose. Contact markers
(green spheres at the hand joints, only on frames whose contact flag is set) and the skeleton of joints-only records
are user geoms added to the scene after ``update_scene``; the frame counter is drawn on the image (Pillow).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.body.constants import HUMANOID_PARENTS, L_HAND, R_HAND, SMPL_PARENTS
from padhoi.geometry import rotations as rot
from padhoi.motion.record import MotionRecord
from padhoi.viz.render_sources import ObjectTrack, RenderSource

DEFAULT_WIDTH, DEFAULT_HEIGHT = 640, 480  # px, the CLI default (the issue asks for >= 640x480)
POSE_CHUNK = 32  # frames skinned per batch
BODY_RGBA = (0.62, 0.70, 0.86, 1.0)
OBJECT_RGBA = (0.93, 0.60, 0.26, 1.0)
SKELETON_RGBA = (0.35, 0.45, 0.70, 1.0)
MARKER_RGBA = (0.0, 0.95, 0.1, 0.8)  # pure green: nothing else in the scene has a green-dominant colour
MARKER_RADIUS = 0.055  # m, a bit wider than a hand so it shows around it
LIGHT_DIR = np.array([0.35, 0.25, -1.0])  # world direction the key light shines along
LIGHT_DISTANCE = 3.0  # key light position: this many scene extents back along LIGHT_DIR from the scene centre
SHADOW_CLIP = 4.0  # MuJoCo vis.map.shadowclip: half-size of the directional light's shadow box, in extents
SHADOW_MAP_PX = 2048  # shadow map size (px): 4096 costs ~3x the frame time on a software (llvmpipe) renderer
# labels of :meth:`RecordRenderer.labels`
LABEL_BACKGROUND, LABEL_BODY, LABEL_OBJECT, LABEL_LEFT_MARKER, LABEL_RIGHT_MARKER = 0, 1, 2, 3, 4
_USER_OBJTYPE = 0  # mjOBJ_UNKNOWN: the objtype of the user geoms this module adds
_USER_BODY_ID, _USER_MARKER_IDS = 10, (0, 1)  # objid of skeleton geoms / [left, right] markers


def default_body_model():
    """The body model of the default profile's ``body`` section (anny unless configured otherwise)."""
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model

    try:
        from padhoi.pipeline import load_raw_profile

        cfg = BodyConfig(**(load_raw_profile("default").get("body") or {}))
    except Exception:  # no profile here: the built-in defaults
        cfg = BodyConfig()
    return load_body_model(cfg)


# ============================================================================ camera
@dataclass
class CameraSpec:
    """A fixed MuJoCo free camera: ``lookat`` (world, m), ``distance`` (m), ``azimuth``/``elevation`` (degrees,
    MuJoCo's convention: forward = (cos el cos az, cos el sin az, sin el))."""

    lookat: np.ndarray
    distance: float
    azimuth: float
    elevation: float


def camera_axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit ``forward``, ``up``, ``right`` (world) of a free camera with these angles (degrees)."""
    a, e = math.radians(azimuth), math.radians(elevation)
    fwd = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
    return fwd, up, np.cross(fwd, up)


def frame_points(
    points: np.ndarray,
    azimuth: float,
    elevation: float,
    fovy_deg: float,
    aspect: float,
    margin: float = 1.08,
) -> CameraSpec:
    """The closest camera with these angles that sees every point of ``points (N, 3)`` (world, m) inside the image,
    ``margin`` times the tightest fit, the points' projection centred."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    fwd, up, right = camera_axes(azimuth, elevation)
    ty = math.tan(math.radians(fovy_deg) / 2) / margin
    tx = ty * aspect
    lookat = 0.5 * (pts.min(0) + pts.max(0))
    dist = 1.0
    for _ in range(4):  # fit the distance, then re-centre the projection, a few times
        q = pts - lookat
        x, y, z = q @ right, q @ up, q @ fwd
        dist = float(max(np.max(np.abs(x) / tx - z), np.max(np.abs(y) / ty - z), 0.5))
        zc = z + dist
        u, v = x / zc, y / zc  # tangent-plane coordinates
        du, dv = 0.5 * (u.max() + u.min()), 0.5 * (v.max() + v.min())
        lookat = lookat + (du * right + dv * up) * dist
    return CameraSpec(lookat, dist, float(azimuth), float(elevation))


def auto_azimuth(root_trans: np.ndarray, root_rot: np.ndarray | None, joints: np.ndarray | None) -> float:
    """Azimuth (degrees) of a camera that sees the body from the front-side: across the pelvis path when it travels
    more than 1 m (on the side the body faces most), else 35° off its mean facing direction."""
    if root_rot is not None:
        yaw = rot.heading_angle(np.asarray(root_rot, np.float64))
        h = np.array([np.cos(yaw).mean(), np.sin(yaw).mean()])
    elif joints is not None and joints.shape[1] >= 3 and joints.shape[1] != 15:  # SMPL hips: left - right
        lr = (joints[:, 1] - joints[:, 2])[:, :2].mean(0)
        h = np.array([lr[1], -lr[0]])
    else:
        h = np.array([1.0, 0.0])
    h = h / max(np.linalg.norm(h), 1e-9)
    xy = np.asarray(root_trans, np.float64)[:, :2]
    xy = xy - xy.mean(0)
    side = None
    if len(xy) > 1:
        w, vecs = np.linalg.eigh(xy.T @ xy)
        axis = vecs[:, -1]
        if np.ptp(xy @ axis) > 1.0:
            side = np.array([-axis[1], axis[0]])
            side = side if side @ h >= 0 else -side
    if side is None:
        c, s = math.cos(math.radians(35)), math.sin(math.radians(35))
        side = np.array([c * h[0] - s * h[1], s * h[0] + c * h[1]])
    return float(math.degrees(math.atan2(-side[1], -side[0])))  # the camera looks along -side


# ============================================================================ scene
_SCENE_XML = """
<mujoco model="padhoi_record">
  <visual>
    <global offwidth="{w}" offheight="{h}" fovy="{fovy}"/>
    <quality shadowsize="{shadowsize}" offsamples="4"/>
    <headlight ambient="0.32 0.32 0.32" diffuse="0.42 0.42 0.42" specular="0.05 0.05 0.05"/>
    <map znear="0.01" zfar="60" shadowclip="{shadowclip}"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="1 1 1" rgb2="0.78 0.83 0.90" width="256"
             height="1536"/>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.97 0.97 0.97" rgb2="0.86 0.87 0.89"
             width="256" height="256"/>
    <material name="floor" texture="checker" texrepeat="{rep} {rep}" reflectance="0" specular="0.1"/>
    <material name="body" rgba="{body_rgba}" specular="0.25" shininess="0.35"/>
    <material name="object" rgba="{object_rgba}" specular="0.2" shininess="0.3"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="{shadow}" pos="{lx} {ly} {lz}" dir="{ldir}"
           diffuse="0.6 0.6 0.6" specular="0.15 0.15 0.15"/>
    <geom name="floor" type="plane" pos="{cx} {cy} 0" size="{half} {half} 0.1" material="floor"
          contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
"""


def _rgba(c: tuple[float, ...]) -> str:
    return " ".join(f"{v:g}" for v in c)


def build_scene_model(
    body_vertices: np.ndarray | None,
    body_faces: np.ndarray | None,
    objects: list[ObjectTrack],
    bounds: np.ndarray,
    width: int,
    height: int,
    fovy_deg: float = 45.0,
    shadows: bool = True,
):
    """The scene ``MjModel``: floor under ``bounds (2, 3)`` (world min/max, m), light, sky, the body mesh (rest
    vertices ``(V, 3)`` world, faces ``(F, 3)``; None = no mesh) on mocap body ``body`` and each object's mesh on
    mocap body ``object_<k>``. Geoms: ``body_mesh``, ``object_<k>``."""
    import mujoco

    center = 0.5 * (bounds[0] + bounds[1])
    half = float(np.max(bounds[1, :2] - bounds[0, :2]) / 2 + 4.0)
    ext = max(float(np.linalg.norm(bounds[1] - bounds[0])), 1.0)
    light_dir = LIGHT_DIR / np.linalg.norm(LIGHT_DIR)
    light_pos = (
        center - light_dir * ext * LIGHT_DISTANCE
    )  # the shadow map spans SHADOW_CLIP * extent around it
    xml = _SCENE_XML.format(
        w=int(width),
        h=int(height),
        fovy=fovy_deg,
        shadowsize=SHADOW_MAP_PX if shadows else 0,
        shadowclip=SHADOW_CLIP,
        shadow="true" if shadows else "false",
        rep=f"{half:.3f}",  # one checker square = 0.5 m
        body_rgba=_rgba(BODY_RGBA),
        object_rgba=_rgba(OBJECT_RGBA),
        lx=f"{light_pos[0]:.4f}",
        ly=f"{light_pos[1]:.4f}",
        lz=f"{light_pos[2]:.4f}",
        ldir=" ".join(f"{v:.4f}" for v in light_dir),
        cx=f"{center[0]:.4f}",
        cy=f"{center[1]:.4f}",
        half=f"{half:.3f}",
    )
    spec = mujoco.MjSpec.from_string(xml)
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE

    def add(name: str, verts: np.ndarray, faces: np.ndarray, material: str) -> None:
        mesh = spec.add_mesh()
        mesh.name = name
        mesh.uservert = np.asarray(verts, np.float64).ravel().tolist()
        mesh.userface = np.asarray(faces, np.int64).ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        b = spec.worldbody.add_body(name=name, mocap=True, mass=1.0, inertia=[1e-3, 1e-3, 1e-3])
        b.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=name,
            material=material,
            contype=0,
            conaffinity=0,
        )

    if body_vertices is not None:
        add("body_mesh", body_vertices, body_faces, "body")
    for k, tr in enumerate(objects):
        add(f"object_{k}", tr.vertices, tr.faces, "object")
    model = spec.compile()
    model.stat.extent = ext  # near/far planes and shadow range scale with it
    model.stat.center[:] = center
    model.vis.map.znear = 0.02 / model.stat.extent  # 2 cm
    return model


# ============================================================================ renderer
def _pose_frames(rec: MotionRecord, body: Any, frames: np.ndarray, betas: Any):
    """Skinned vertices ``(n, V, 3)`` and FK joints ``(n, 24, 3)`` (world, m) of source frames ``frames``."""
    import torch

    from padhoi.retarget.body_utils import forward_at_pelvis, pelvis_rest_offset

    dt = body.dtype
    with torch.no_grad():
        off = pelvis_rest_offset(body, betas)
        joints, _, verts = forward_at_pelvis(
            body,
            torch.as_tensor(rec.root_trans[frames], dtype=dt),
            rot.quat_to_matrix(torch.as_tensor(rec.root_rot[frames], dtype=dt)),
            rot.quat_to_matrix(torch.as_tensor(rec.local_rot[frames], dtype=dt)),
            betas,
            offset=off,
            vertices=True,
        )
    return verts.numpy(), joints.numpy()


class RecordRenderer:
    """Renders frames of a :class:`RenderSource` (objects already meshed, :func:`attach_object_meshes`) from one
    fixed camera framing ``frames``. Use as a context manager (it owns a GL context)::

        with RecordRenderer(src, body, 640, 480) as r:
            rgb = r.render(t)            # (H, W, 3) uint8, overlay included
            lab = r.labels(t)            # (H, W) int: LABEL_* per pixel
            px = r.project(points)       # (N, 2) pixel (column, row) of world points
    """

    def __init__(
        self,
        src: RenderSource,
        body: Any = None,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        frames: np.ndarray | None = None,
        azimuth: float | None = None,
        elevation: float = -15.0,
        shadows: bool = True,
        overlay: bool = True,
    ) -> None:
        from padhoi.viz.mujoco_render import gl_backend

        self.backend = gl_backend()
        if self.backend == "matplotlib":
            raise RuntimeError(
                "no GL backend (EGL/OSMesa) works here; install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 "
                "(or libosmesa6 and MUJOCO_GL=osmesa)"
            )
        import mujoco
        import torch

        self.src, self.rec = src, src.record
        rec = self.rec
        self.width, self.height, self.overlay = int(width), int(height), overlay
        n = rec.num_frames
        self.frames = np.arange(n) if frames is None else np.clip(np.asarray(frames, int), 0, n - 1)
        for tr in src.objects:
            if tr.vertices is None:
                raise ValueError(f"object {tr.object_id!r} has no mesh: call attach_object_meshes first")
        self.mode = (
            "mesh" if body is not None and rec.skeleton == "smpl22" and rec.has_rotations else "skeleton"
        )
        self.body = body
        self.fk_joint_error_m: float | None = None
        self.betas_used = "n/a"
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._pos = {int(t): k for k, t in enumerate(self.frames)}
        sample = self.frames[
            np.linspace(0, len(self.frames) - 1, min(24, len(self.frames))).round().astype(int)
        ]
        if self.mode == "mesh":
            nb = body.num_betas
            if rec.betas is not None and rec.betas.shape == (nb,):
                self.betas = torch.as_tensor(rec.betas, dtype=body.dtype)
                self.betas_used = "record's betas"
            else:
                self.betas = torch.zeros(nb, dtype=body.dtype)
                self.betas_used = "mean shape" + (
                    "" if rec.betas is None else f" (record betas {rec.betas.shape})"
                )
            verts_s, joints_s = _pose_frames(rec, body, sample, self.betas)
            self.joints = self._pose_all_joints()
            self.faces = body.faces.numpy()
            if rec.joints is not None and rec.joints.shape[1] == self.joints.shape[1]:
                self.fk_joint_error_m = float(np.linalg.norm(self.joints - rec.joints, axis=-1).max())
            pts = [verts_s.reshape(-1, 3), self.joints[self.frames].reshape(-1, 3)]
            rest = verts_s[0]
        else:
            self.joints = np.asarray(rec.joints if rec.joints is not None else rec.fk_joints(), np.float64)
            self.faces = None
            pts = [
                self.joints[self.frames].reshape(-1, 3) + d for d in (np.zeros(3), [0, 0, 0.12], [0, 0, -0.1])
            ]
            rest = None
        for tr in src.objects:
            q = tr.rot[sample]
            pts.append(
                (rot.quat_to_matrix(q)[:, None] @ tr.vertices[None, :, :, None])[..., 0].reshape(-1, 3)
                + np.repeat(tr.trans[sample], len(tr.vertices), 0)
            )
        allp = np.concatenate([np.asarray(p, np.float64) for p in pts])
        allp = np.concatenate([allp, allp[:1] * [1, 1, 0]])  # the floor under the body is in view too
        self.bounds = np.stack([allp.min(0), allp.max(0)])
        if azimuth is None:
            azimuth = auto_azimuth(rec.root_trans, rec.root_rot, self.joints)
        fovy = 45.0
        self.camera = frame_points(allp, azimuth, elevation, fovy, self.width / self.height)
        self.model = build_scene_model(
            rest, self.faces, src.objects, self.bounds, self.width, self.height, fovy, shadows
        )
        m = self.model
        self.data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, self.data)
        mujoco.mj_camlight(m, self.data)  # light positions/directions (mj_kinematics leaves them at 0)
        self._body_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "body_mesh")
        self._object_geoms = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"object_{k}") for k in range(len(src.objects))
        ]
        self._object_bodies = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"object_{k}") for k in range(len(src.objects))
        ]
        if self.mode == "mesh":
            mid = int(m.geom_dataid[self._body_geom])
            self._mesh_id = mid
            self._va, self._nv = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
            self._na = int(m.mesh_normaladr[mid])
            fa, fn = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
            if (
                self._nv != len(rest)
                or int(m.mesh_normalnum[mid]) != self._nv
                or not np.array_equal(m.mesh_facenormal[fa : fa + fn], m.mesh_face[fa : fa + fn])
            ):
                raise RuntimeError("MuJoCo changed the body mesh's vertex layout; cannot update it per frame")
            self._g_pos = self.data.geom_xpos[self._body_geom].copy()
            self._g_rot = self.data.geom_xmat[self._body_geom].reshape(3, 3).copy()
            self._faces_t = torch.as_tensor(self.faces, dtype=torch.long)
        self._renderer = mujoco.Renderer(m, self.height, self.width, max_geom=2000)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._cam.lookat[:] = self.camera.lookat
        self._cam.distance = self.camera.distance
        self._cam.azimuth, self._cam.elevation = self.camera.azimuth, self.camera.elevation
        self._opt = mujoco.MjvOption()
        self._renderer.update_scene(self.data, self._cam, self._opt)
        glcam = self._renderer.scene.camera[0]
        self._glcam = {
            k: np.array(getattr(glcam, k), np.float64)
            for k in (
                "pos",
                "forward",
                "up",
                "frustum_center",
                "frustum_bottom",
                "frustum_top",
                "frustum_near",
            )
        }
        self._font = None

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> RecordRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ geometry
    def _pose_all_joints(self) -> np.ndarray:
        """FK joints ``(T, 24, 3)`` of every frame (cheap: no skinning)."""
        import torch

        from padhoi.retarget.body_utils import pelvis_rest_offset

        rec, b, dt = self.rec, self.body, self.body.dtype
        with torch.no_grad():
            off = pelvis_rest_offset(b, self.betas)
            out = b.forward(
                torch.as_tensor(rec.root_trans, dtype=dt) - off,
                rot.quat_to_matrix(torch.as_tensor(rec.root_rot, dtype=dt)),
                rot.quat_to_matrix(torch.as_tensor(rec.local_rot, dtype=dt)),
                self.betas,
            )
        return out.joints.numpy().astype(np.float64)

    def body_vertices(self, t: int) -> np.ndarray:
        """Skinned body vertices ``(V, 3)`` (world, m) at source frame ``t`` (skinned ``POSE_CHUNK`` frames at a
        time, in the order of ``self.frames``)."""
        t = int(t)
        if t not in self._cache:
            k = self._pos.get(t)
            chunk = np.array([t]) if k is None else self.frames[k : k + POSE_CHUNK]
            verts, _ = _pose_frames(self.rec, self.body, chunk, self.betas)
            self._cache = {int(c): verts[i] for i, c in enumerate(chunk)}
        return self._cache[t]

    def hand_positions(self, t: int) -> np.ndarray:
        """``(2, 3)`` world [left, right] hand points (m) where the contact markers go."""
        j = self.joints[int(t)]
        if j.shape[0] == 15:  # humanoid15: left_hand, right_hand bodies
            return j[[8, 5]]
        return j[[L_HAND, R_HAND]] if j.shape[0] > R_HAND else j[[20, 21]]

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(N, 2)`` (column, row; row 0 at the top) of world points ``(N, 3)`` in this camera."""
        c = self._glcam
        right = np.cross(c["forward"], c["up"])
        q = np.asarray(points, np.float64).reshape(-1, 3) - c["pos"]
        z = q @ c["forward"]
        near = float(c["frustum_near"])
        xn, yn = near * (q @ right) / z, near * (q @ c["up"]) / z
        top, bottom = float(c["frustum_top"]), float(c["frustum_bottom"])
        halfw = 0.5 * (top - bottom) * self.width / self.height
        col = (xn - (float(c["frustum_center"]) - halfw)) / (2 * halfw) * self.width
        row = (top - yn) / (top - bottom) * self.height
        return np.stack([col, row], -1)

    # ------------------------------------------------------------------ drawing
    def _set_frame(self, t: int) -> None:
        import mujoco

        m, d = self.model, self.data
        for k, tr in enumerate(self.src.objects):
            mocap = int(m.body_mocapid[self._object_bodies[k]])
            d.mocap_pos[mocap] = tr.trans[t]
            d.mocap_quat[mocap] = tr.rot[t]
        mujoco.mj_kinematics(m, d)
        if self.mode == "mesh":
            import torch

            from padhoi.body.kinematic import vertex_normals

            v = self.body_vertices(t)
            n = vertex_normals(torch.as_tensor(v, dtype=torch.float64), self._faces_t).numpy()
            m.mesh_vert[self._va : self._va + self._nv] = (v - self._g_pos) @ self._g_rot
            m.mesh_normal[self._na : self._na + self._nv] = n @ self._g_rot
            r = self._renderer
            if getattr(r, "_gl_context", None) is not None:
                r._gl_context.make_current()
            mujoco.mjr_uploadMesh(m, r._mjr_context, self._mesh_id)

    def _add_user_geoms(self, t: int) -> None:
        import mujoco

        scn = self._renderer.scene

        def new(gtype: int, rgba: tuple[float, ...], objid: int):
            if scn.ngeom >= scn.maxgeom:
                return None
            g = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(
                g, gtype, np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.asarray(rgba, np.float32)
            )
            g.objtype, g.objid, g.segid, g.category = (
                _USER_OBJTYPE,
                objid,
                scn.ngeom,
                mujoco.mjtCatBit.mjCAT_DECOR,
            )
            scn.ngeom += 1
            return g

        if self.mode == "skeleton":
            j = self.joints[t]
            parents = HUMANOID_PARENTS if j.shape[0] == 15 else SMPL_PARENTS[: j.shape[0]]
            for c, p in enumerate(parents):
                if p < 0:
                    continue
                g = new(mujoco.mjtGeom.mjGEOM_CAPSULE, SKELETON_RGBA, _USER_BODY_ID)
                if g is not None:
                    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.035, j[p], j[c])
            for pnt in j:
                g = new(mujoco.mjtGeom.mjGEOM_SPHERE, SKELETON_RGBA, _USER_BODY_ID)
                if g is not None:
                    g.size[:] = [0.045, 0.045, 0.045]
                    g.pos[:] = pnt
        contacts = self.rec.contacts
        if contacts is None:
            return
        hands = self.hand_positions(t)
        for side in (0, 1):
            if contacts[t, side]:
                g = new(mujoco.mjtGeom.mjGEOM_SPHERE, MARKER_RGBA, _USER_MARKER_IDS[side])
                if g is not None:
                    g.size[:] = [MARKER_RADIUS] * 3
                    g.pos[:] = hands[side]
                    g.emission, g.specular = 0.4, 0.0

    def _update(self, t: int) -> None:
        self._set_frame(t)
        self._renderer.update_scene(self.data, self._cam, self._opt)
        self._add_user_geoms(t)

    def render(self, t: int, overlay: bool | None = None) -> np.ndarray:
        """RGB frame ``(H, W, 3)`` uint8 of source frame ``t``; the text overlay (name, frame counter, time,
        contacts) unless ``overlay`` is False (default: the renderer's setting)."""
        t = int(t)
        self._update(t)
        img = self._renderer.render().copy()
        if self.overlay if overlay is None else overlay:
            img = self._draw_overlay(img, t)
        return img

    def labels(self, t: int) -> np.ndarray:
        """``(H, W)`` int8 label per pixel at source frame ``t``: ``LABEL_BACKGROUND`` (floor, sky), ``LABEL_BODY``
        (mesh or skeleton), ``LABEL_OBJECT``, ``LABEL_LEFT_MARKER``, ``LABEL_RIGHT_MARKER`` (no overlay)."""
        import mujoco

        self._update(int(t))
        r = self._renderer
        r.enable_segmentation_rendering()
        try:
            seg = r.render()
        finally:
            r.disable_segmentation_rendering()
        objid, objtype = seg[..., 0], seg[..., 1]
        out = np.zeros(objid.shape, np.int8)
        is_geom = objtype == int(mujoco.mjtObj.mjOBJ_GEOM)
        user = objtype == _USER_OBJTYPE
        out[is_geom & (objid == self._body_geom)] = LABEL_BODY
        out[is_geom & np.isin(objid, self._object_geoms)] = LABEL_OBJECT
        out[user & (objid == _USER_BODY_ID)] = LABEL_BODY
        out[user & (objid == _USER_MARKER_IDS[0])] = LABEL_LEFT_MARKER
        out[user & (objid == _USER_MARKER_IDS[1])] = LABEL_RIGHT_MARKER
        return out

    def _draw_overlay(self, img: np.ndarray, t: int) -> np.ndarray:
        from PIL import Image, ImageDraw, ImageFont

        if self._font is None:
            size = max(8, round(self.height / 30))  # px: 16 at 480 rows
            try:
                self._font = ImageFont.load_default(size=size)
            except TypeError:  # Pillow < 10.1
                self._font = ImageFont.load_default()
        rec, n = self.rec, self.rec.num_frames
        c = rec.contacts
        hands = (
            "n/a"
            if c is None
            else (" ".join(s for s, on in zip(("left", "right"), c[t], strict=True) if on) or "none")
        )
        name = rec.name if len(rec.name) <= 48 else rec.name[:45] + "..."
        lines = [name, f"frame {t:4d} / {n - 1}   {t / rec.fps:6.2f} s", f"hand contact: {hands}"]
        im = Image.fromarray(img)
        draw = ImageDraw.Draw(im, "RGBA")
        pad = max(4, self.height // 80)
        boxes = [draw.textbbox((0, 0), s, font=self._font) for s in lines]
        lh = max(b[3] - b[1] for b in boxes) + pad
        w = max(b[2] - b[0] for b in boxes) + 2 * pad
        draw.rectangle([pad, pad, pad + w, pad + lh * len(lines) + pad], fill=(20, 20, 30, 150))
        for k, s in enumerate(lines):
            draw.text((2 * pad, 1.5 * pad + k * lh), s, font=self._font, fill=(255, 255, 255, 255))
        return np.asarray(im)

    def describe(self) -> dict[str, Any]:
        """What was drawn: body mode, shape, FK error against the record's joints, objects and their geometry,
        contact frames, camera."""
        c = self.rec.contacts
        return {
            "body": f"{getattr(self.body, 'backend_name', 'body')} mesh"
            if self.mode == "mesh"
            else "skeleton",
            "betas": self.betas_used,
            "fk_joint_error_m": self.fk_joint_error_m,
            "objects": {tr.object_id: tr.geometry for tr in self.src.objects},
            "contact_frames": None if c is None else int(c[self.frames].any(-1).sum()),
            "camera": {
                "lookat": [round(float(v), 3) for v in self.camera.lookat],
                "distance_m": round(self.camera.distance, 3),
                "azimuth_deg": round(self.camera.azimuth, 1),
                "elevation_deg": round(self.camera.elevation, 1),
            },
            "renderer": self.backend,
        }


def render_record_video(
    src: RenderSource,
    out: str | Path,
    body: Any = None,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    stride: int = 1,
    max_frames: int | None = None,
    azimuth: float | None = None,
    elevation: float = -15.0,
    shadows: bool = True,
) -> dict[str, Any]:
    """Render every ``stride``-th frame (at most ``max_frames``, the last frame always included) of ``src`` to the
    video ``out`` (.mp4/.gif, at ``fps / stride``) and an 8-frame strip ``<out stem>_strip.png`` beside it. Returns
    :meth:`RecordRenderer.describe` plus ``video``, ``strip``, ``frames``, ``size``, ``render_fps`` (frames/s)."""
    import time

    from padhoi.viz.video import write_video_and_strip

    out = Path(out)
    n = src.record.num_frames
    idx = np.arange(0, n, max(1, stride))
    if max_frames is not None:
        idx = idx[: max(1, max_frames)]
    if idx[-1] != n - 1 and (max_frames is None or len(idx) < max_frames):
        idx = np.append(idx, n - 1)
    with RecordRenderer(
        src, body, width, height, idx, azimuth=azimuth, elevation=elevation, shadows=shadows
    ) as r:
        t0 = time.perf_counter()
        frames = [r.render(t) for t in idx]
        secs = time.perf_counter() - t0
        info = r.describe()
    _, strip = write_video_and_strip(frames, out, fps=src.record.fps / max(1, stride))
    return {
        **info,
        "video": str(out),
        "strip": str(strip),
        "frames": len(frames),
        "size": [int(width), int(height)],
        "render_fps": round(len(frames) / max(secs, 1e-9), 2),
    }


__all__ = [
    "DEFAULT_HEIGHT",
    "DEFAULT_WIDTH",
    "LABEL_BACKGROUND",
    "LABEL_BODY",
    "LABEL_LEFT_MARKER",
    "LABEL_OBJECT",
    "LABEL_RIGHT_MARKER",
    "CameraSpec",
    "RecordRenderer",
    "auto_azimuth",
    "camera_axes",
    "default_body_model",
    "frame_points",
    "render_record_video",
]
