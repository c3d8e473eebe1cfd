"""MuJoCo Warp physics for the batched env: N worlds of one padded scene model, stepped together on a Warp device.

``sim.physics_backend = "warp"`` swaps :meth:`BatchedHOISim.physics` (N separate ``MjData`` stepped by a thread
pool) for :class:`WarpPhysics`: one ``mujoco_warp`` model + data holding all N worlds, stepped as
``step2 → (substeps-1)×step → step1`` like the CPU path, with the same state sensors read back as one
(N, nsensordata + A) host array. Everything downstream (decoding, observations, AMP features, rewards, success,
falls, resets) is the CPU env's numpy code, unchanged: one implementation of the formulas, never a second copy.

Resets stay on the CPU: :meth:`Scene.reset` builds an episode's start in its own ``MjModel``/``MjData`` (layout,
RSI, floor correction), then :meth:`WarpPhysics.load` copies that world's model rows and state into the batch.

Per-world objects (what MuJoCo Warp allows): all worlds share one model *structure* — the humanoid, the floor and
``K`` object box geoms, ``K`` = the most primitives of any object in the set (every object primitive is a box,
``scene.object_body_xml``). A world whose object has ``k < K`` primitives gets the other ``K − k`` slots as
1e-4 m boxes at its first primitive's centre (inside the object, so they touch nothing the object does not).
The model fields that differ between the set's objects (geom sizes/poses/bounds, body inertia, …; found by
comparing the compiled CPU models at construction) and those an episode sets (object mass, inertia, friction,
a fixed object's pose) are batched per world; a differing field that MuJoCo Warp cannot batch (a geom type,
a contact bitmask) is a ``ValueError`` naming the object and the field. MuJoCo Warp computes in float32 (the CPU path in
float64): trajectories agree closely over a few control steps and then drift apart as any two
chaotic simulations do (``tests/sim/test_sim_warp.py`` states the tolerances).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.scene import Scene, SceneObject, compile_scene_model

PAD_HALF_EXTENT_M = 1e-4  # half edge of an unused object slot's box
# fields an episode writes into its scene's model (Scene.reset / set_object_params): always batched
EPISODE_FIELDS = ("body_pos", "body_quat", "body_mass", "body_inertia", "geom_friction")
# world state copied from a freshly reset CPU scene
STATE_FIELDS = ("qpos", "qvel", "ctrl", "qacc_warmstart", "act")


def _import_warp() -> tuple[Any, Any]:
    try:
        import mujoco_warp as mjw
        import warp as wp
    except ImportError as e:  # pragma: no cover - the test extra installs it
        raise ImportError(
            "sim.physics_backend='warp' needs MuJoCo Warp: pip install 'padhoi[warp]' (mujoco-warp==4.0.0)"
        ) from e
    return wp, mjw


def model_array_fields() -> tuple[str, ...]:
    """Names of the MuJoCo Warp ``Model`` array fields."""
    from mujoco_warp._src import types, warp_util

    return tuple(f.name for f in dataclasses.fields(types.Model) if warp_util.is_array_spec(f.type))


def batchable_fields() -> tuple[str, ...]:
    """Names of the MuJoCo Warp ``Model`` array fields that may hold one row per world (spec ``("*", ...)``)."""
    from mujoco_warp._src import types

    specs = {f.name: f.type for f in dataclasses.fields(types.Model)}
    return tuple(f for f in model_array_fields() if tuple(getattr(specs[f], "shape", ()))[:1] == ("*",))


class WarpPhysics:
    """``n_worlds`` copies of the task's scene on one Warp device (``device``: ``"cpu"``, ``"cuda:0"``, None = Warp's
    default). ``load(i, scene)`` takes world ``i`` from a reset CPU scene; ``step(ctrl)`` advances all worlds one
    control step and returns the (N, nsensordata + A) float64 rows the CPU path fills (sensordata | actuator_force)."""

    def __init__(
        self,
        sim: SimConfig,
        objects: Sequence[SceneObject],
        fixed: bool,
        n_worlds: int,
        device: str | None = None,
        contacts_per_world: int = 64,
        constraints_per_world: int = 256,
    ) -> None:
        wp, mjw = _import_warp()
        self._mjw = mjw
        self.device = wp.get_device(device)
        self.n, self.substeps = int(n_worlds), sim.substeps
        self.slots = max(len(o.primitives) for o in objects)
        widest = max(objects, key=lambda o: len(o.primitives))
        template = compile_scene_model(sim, widest, fixed)
        # box-box (feet, hands, the object's boxes) through MuJoCo Warp's port of MuJoCo's primitive box-box collider,
        # as the CPU path does: Warp's default (convex CCD) finds 1-2 of the 4+ contacts of a foot on a box
        template.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
        self.object_geom0 = int(np.flatnonzero(template.geom_bodyid == template.nbody - 1)[0])
        if self.object_geom0 + self.slots != template.ngeom:
            raise RuntimeError("the object's geoms must come last in the scene model (scene.scene_mjcf)")
        models = [compile_scene_model(sim, o, fixed) for o in objects]
        batchable = set(batchable_fields())
        # the template's body_geomnum holds for every world (the pad geoms exist); body_simple (MuJoCo's "inertia
        # needs no rotation" flag) means nothing for a fixed object, which has no degrees of freedom; dof_length
        # (a free object's rotational dof scale) is read only by island sleeping, which the scenes never enable
        if template.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP):
            raise ValueError("sim.physics_backend='warp' needs sleeping off in the scene model")
        exempt = {"body_geomnum", "dof_length"} | ({"body_simple"} if fixed else set())
        shared = [f for f in model_array_fields() if hasattr(template, f) and f not in exempt]
        ref_rows = {f: self._rows(template, f) for f in shared}
        varying = set()
        for obj, m in zip(objects, models, strict=True):
            for f in shared:
                if not np.array_equal(self._rows(m, f), ref_rows[f]):
                    if f not in batchable:
                        raise ValueError(
                            f"object {obj.object_id!r}: model field {f} differs from the batch's and MuJoCo Warp "
                            "cannot hold it per world; train this object set with sim.physics_backend='threads'"
                        )
                    varying.add(f)
        self.fields = tuple(sorted(varying | set(EPISODE_FIELDS)))
        with wp.ScopedDevice(self.device):
            self.model = mjw.put_model(template, batch_sizes=dict.fromkeys(self.fields, self.n))
            data0 = mujoco.MjData(template)
            mujoco.mj_forward(template, data0)
            self.data = mjw.put_data(
                template,
                data0,
                nworld=self.n,
                nconmax=contacts_per_world,
                njmax=constraints_per_world,
            )
        self._model_host = {f: getattr(self.model, f).numpy() for f in self.fields}
        self._state_host: dict[str, np.ndarray] = {}
        self._dirty = np.zeros(self.n, bool)

    # ------------------------------------------------------------------ model rows
    def _rows(self, m: mujoco.MjModel, field: str) -> np.ndarray:
        """``m.<field>`` laid out as one world's rows of the template (object geoms padded to ``slots``)."""
        a = np.asarray(getattr(m, field))
        n_pad = self.slots - (m.ngeom - self.object_geom0)
        if field.startswith("geom_") and a.shape[:1] == (m.ngeom,) and n_pad:
            a = np.concatenate([a, self._pad_rows(field, a, n_pad)])
        return a

    def _pad_rows(self, field: str, a: np.ndarray, n_pad: int) -> np.ndarray:
        """Rows of the ``n_pad`` unused object slots: the first object geom's, shrunk to a 1e-4 m box at its
        centre (size, local AABB, bounding radius)."""
        row = a[self.object_geom0 : self.object_geom0 + 1].copy()
        if field == "geom_size":
            row[:] = PAD_HALF_EXTENT_M
        elif field == "geom_aabb":  # (6,) = local centre (3) | half sizes (3)
            row[:, :3] = 0.0
            row[:, 3:] = PAD_HALF_EXTENT_M
        elif field == "geom_rbound":
            row[:] = PAD_HALF_EXTENT_M * np.sqrt(3.0)
        return np.repeat(row, n_pad, axis=0)

    # ------------------------------------------------------------------ loads
    def load(self, i: int, scene: Scene) -> None:
        """World ``i`` := ``scene`` (its model's batched fields and its current state; a freshly reset scene)."""
        m, d = scene.model, scene.data
        for f in self.fields:
            dst = self._model_host[f]
            dst[i] = self._rows(m, f).reshape(dst.shape[1:])
        if not self._state_host:
            self._state_host = {f: getattr(self.data, f).numpy() for f in STATE_FIELDS}
        for f in STATE_FIELDS:
            self._state_host[f][i] = getattr(d, f)
        self._dirty[i] = True

    def _flush(self) -> None:
        """Upload the worlds loaded since the last step (their rows; the others keep their device state), then
        recompute their position/velocity stage (``step1``, idempotent for the other worlds)."""
        if not self._dirty.any():
            return
        for f in self.fields:
            getattr(self.model, f).assign(self._model_host[f])
        fresh = self._dirty
        for f in STATE_FIELDS:
            live = getattr(self.data, f)
            if live.size == 0:
                continue
            current = live.numpy()
            current[fresh] = self._state_host[f][fresh]
            live.assign(current)
        self._dirty[:] = False
        self._mjw.step1(self.model, self.data)

    # ------------------------------------------------------------------ step
    def step(self, ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Write (N, A) PD targets, advance every world one control step. Returns ``(rows, unstable)``: the
        (N, nsensordata + A) float64 sensordata | actuator_force after the step, and (N,) bool worlds whose
        state is not finite (MuJoCo Warp does not reset diverged worlds; the env resets them)."""
        mjw = self._mjw
        self._flush()
        self.data.ctrl.assign(np.asarray(ctrl, np.float32))
        mjw.step2(self.model, self.data)
        for _ in range(self.substeps - 1):
            mjw.step(self.model, self.data)
        mjw.step1(self.model, self.data)
        sens = self.data.sensordata.numpy()
        force = self.data.actuator_force.numpy()
        rows = np.concatenate([sens, force], axis=1).astype(np.float64)
        unstable = ~np.isfinite(rows).all(axis=1)
        return rows, unstable

    def contact_counts(self) -> np.ndarray:
        """(N,) int contacts per world in the current contact list."""
        n = int(self.data.nacon.numpy()[0])
        world = self.data.contact.worldid.numpy()[:n]
        return np.bincount(world, minlength=self.n)
