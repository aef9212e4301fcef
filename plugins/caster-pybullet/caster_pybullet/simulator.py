"""The ``pybullet`` Simulator: batched rollouts of joint-target trajectories in a Bullet twin.

The same scene files and the same Panda URDF as the ``mujoco`` twin, built by another engine:
:mod:`caster_pybullet.plan` turns the scene into bodies, :mod:`caster_pybullet.world` builds
them in Bullet, :mod:`caster_pybullet.rollout` runs rows (clock, forces, limits, stability),
:mod:`caster_pybullet.rendering` draws images.

What :meth:`PybulletSimulator.rollout` reports, per candidate ``b``:

- ``object_poses`` ``(B, T, M, 7)``: each movable object's frame ``O`` in ``W`` at each frame end;
- ``ee_poses`` ``(B, T, 7)``: the robot's TCP link frame in ``W``;
- ``joint_positions`` ``(B, T, J)``: the arm joints in the robot description's order (rad);
- ``peak_contact_force_n`` ``(B, M)``: the largest resultant contact force, over every physics
  step, between object m and the robot, or between m and an object held by both fingers;
- ``joint_limit_margin`` ``(B,)``: the smallest of ``q - lower`` and ``upper - q`` (rad) over
  the commanded targets (every frame) and the simulated arm joints (every physics step);
- ``unstable`` ``(B,)``: non-finite targets (the row is not simulated), or at a frame end a
  non-finite pose, an object faster than ``unstable_speed_m_s`` or anything turning faster
  than ``unstable_spin_rad_s``. Unstable rows hold NaN.

State. The current state is a flat vector (:meth:`caster_pybullet.world.PhysicsWorld.state`)
that only :meth:`load` and :meth:`restore` change; ``snapshot`` stores it with the scene and
the config. Every row starts in a freshly built world set to it, so rows are independent of
their batch and process and a restored state reproduces a rollout bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.rollouts import check_rollout_targets, frame_ends
from caster_core.snapshots import pack_snapshot, unpack_snapshot
from caster_core.specs import SceneSpec
from caster_core.types import Observation, RolloutBatch
from caster_pybullet.bullet import pb
from caster_pybullet.plan import ScenePlan, build_plan
from caster_pybullet.rollout import pool, process_count, run_chunk, simulate_row
from caster_pybullet.specs import PybulletConfig
from caster_pybullet.world import PhysicsWorld

F = NDArray[np.float64]



class PybulletSimulator:
    """A Bullet twin of a :class:`~caster_core.specs.SceneSpec` (see the module docstring)."""

    def __init__(self, config: PybulletConfig) -> None:
        self.config = config
        self._plan: ScenePlan | None = None
        self._scene: SceneSpec | None = None
        self._client: int | None = None
        self._world: PhysicsWorld | None = None
        self._state: F | None = None
        self._renderer: Any = None

    # --- scene and state -----------------------------------------------------------------

    @property
    def object_names(self) -> tuple[str, ...]:
        """The movable objects in scene order (empty before :meth:`load`)."""
        return self._plan.object_names if self._plan is not None else ()

    @property
    def num_joints(self) -> int:
        """``J``, the arm joints of the scene's robot (0 before :meth:`load`)."""
        return self._plan.robot.num_joints if self._plan is not None else 0

    @property
    def world(self) -> PhysicsWorld:
        """The in-process physics world (its bodies hold whatever ran last; see :meth:`state`)."""
        self._require()
        assert self._world is not None
        return self._world

    @property
    def state(self) -> F:
        """The current state vector (a copy)."""
        self._require()
        assert self._state is not None
        return self._state.copy()

    @property
    def plan(self) -> ScenePlan:
        return self._require()

    def _require(self) -> ScenePlan:
        if self._plan is None:
            raise BadInputError("the pybullet simulator has no scene", "call load(scene) first")
        return self._plan

    def load(self, scene: SceneSpec) -> None:
        plan = build_plan(scene)
        if self._client is None or not pb.isConnected(self._client):
            self._client = pb.connect(pb.DIRECT)
        world = PhysicsWorld(self._client, plan, self.config)
        state = world.initial_state()
        self._close_renderer()
        self._plan, self._scene, self._world, self._state = plan, scene, world, state

    def snapshot(self) -> bytes:
        self._require()
        assert self._scene is not None and self._state is not None
        return pack_snapshot(self._scene, self.config, self._state)

    def restore(self, state: bytes) -> None:
        scene, vector = unpack_snapshot(state, "pybullet", self.config)
        if self._scene is None or self._scene != scene:
            self.load(scene)
        if vector.shape != (self.world.state_size(),):
            raise BadInputError("the snapshot's state does not fit its scene", "was it made by another version?")
        self._state = vector

    def close(self) -> None:
        """Disconnect the in-process Bullet clients (the worker processes are shared and stay)."""
        self._close_renderer()
        if self._client is not None and pb.isConnected(self._client):
            pb.disconnect(self._client)
        self._client, self._world = None, None

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown may have torn pybullet down
            pass

    # --- rollout -------------------------------------------------------------------------

    def _check_targets(self, joint_targets: F, gripper_targets: F, fps: float) -> tuple[F, F]:
        q, g = check_rollout_targets(joint_targets, gripper_targets, fps, self._require().robot.arm_joints)
        frame_ends(q.shape[1], float(fps), self.config.timestep_s)
        return q, g

    def rollout(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        plan = self._require()
        q, g = self._check_targets(joint_targets, gripper_targets, fps)
        B = q.shape[0]
        rows = self._rows(q, g, float(fps))
        return RolloutBatch(
            object_names=plan.object_names,
            object_poses=np.stack([r["object_poses"] for r in rows]),
            ee_poses=np.stack([r["ee_poses"] for r in rows]),
            joint_positions=np.stack([r["joint_positions"] for r in rows]),
            peak_contact_force_n=np.stack([r["peak_contact_force_n"] for r in rows]).reshape(B, len(plan.object_names)),
            joint_limit_margin=np.array([r["joint_limit_margin"] for r in rows], dtype=np.float64),
            unstable=np.array([r["unstable"] for r in rows], dtype=bool),
        )

    def _rows(self, q: F, g: F, fps: float) -> list[dict[str, Any]]:
        plan, state = self._require(), self.state
        B = q.shape[0]
        processes = min(process_count(self.config), B)
        if processes <= 1:
            return [simulate_row(self.world, state, q[b], g[b], fps) for b in range(B)]
        chunks = np.array_split(np.arange(B), processes)
        executor = pool(process_count(self.config))
        config_json = self.config.model_dump_json()
        futures = [executor.submit(run_chunk, plan, config_json, state, q[c], g[c], fps) for c in chunks]
        return [row for future in futures for row in future.result()]

    # --- rendering -----------------------------------------------------------------------

    def _scene_renderer(self) -> Any:
        from caster_pybullet.rendering import SceneRenderer

        plan = self._require()
        if self._renderer is None or self._renderer.plan is not plan:
            self._close_renderer()
            self._renderer = SceneRenderer(plan, self.config)
        return self._renderer

    def _current(self) -> tuple[F, F, float]:
        """Every scene object's pose ``(N, 7)``, the arm ``(J,)`` and the finger opening (m) now."""
        world, state = self.world, self.state
        world.build()
        world.set_state(state)
        J = self.num_joints
        return world.all_object_poses(), state[:J].copy(), float(state[J:J + 2].mean())

    def render(self, camera: str) -> Observation:
        """RGB, depth (metres along the optical axis, 0 where nothing is hit) and per-object
        segmentation (scene object index + 1, 0 for the rest) of the current state from the
        scene camera ``camera``."""
        renderer = self._scene_renderer()
        spec = renderer.camera(camera)
        poses, q, finger = self._current()
        renderer.place(poses, q, finger)
        rgb, depth, segmentation = renderer.draw(spec)
        return Observation(rgb=rgb, depth=depth, intrinsics=spec.intrinsics(), X_WC=spec.X_WC(),
                           segmentation=segmentation, labels=dict(self.plan.labels))

    def render_poses(
        self, camera: str, object_poses: F, robot_q: F | None = None
    ) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.int32]]:
        """Capability ``pose_render``: frames with the movable objects at ``object_poses``
        ``(T, M, 7)`` (``X_WO`` in ``W``, :attr:`object_names` order), the arm at ``robot_q``
        ``(J,)`` rad (``None``: as now) and fixed objects where they are. Returns RGB ``uint8
        (T, H, W, 3)``, depth ``float32 (T, H, W)`` m and segmentation ``int32 (T, H, W)``.
        Kinematic only: no physics runs and the state is unchanged."""
        plan = self._require()
        renderer = self._scene_renderer()
        spec = renderer.camera(camera)
        poses = renderer.check_poses(object_poses, len(plan.object_names), plan.object_names)
        current, q, finger = self._current()
        if robot_q is not None:
            q = np.asarray(robot_q, dtype=np.float64)
            if q.shape != (self.num_joints,) or not np.all(np.isfinite(q)):
                raise BadInputError(f"render_poses: robot_q must be ({self.num_joints},) finite joint angles, got {q.shape}")
        scene_index = {name: i for i, name in enumerate(plan.labels[k] for k in sorted(plan.labels))}
        movable = [scene_index[name] for name in plan.object_names]
        T = poses.shape[0]
        rgb = np.empty((T, spec.height, spec.width, 3), dtype=np.uint8)
        depth = np.empty((T, spec.height, spec.width), dtype=np.float32)
        segmentation = np.empty((T, spec.height, spec.width), dtype=np.int32)
        for t in range(T):
            frame = current.copy()
            frame[movable] = poses[t]
            renderer.place(frame, q, finger)
            rgb[t], depth[t], segmentation[t] = renderer.draw(spec)
        return rgb, depth, segmentation
