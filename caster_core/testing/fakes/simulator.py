"""A fake Simulator: a kinematic toy twin whose three "joints" are the tool position."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from caster_core.errors import BadInputError
from caster_core.geometry import normalize_quat
from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig, SceneSpec
from caster_core.testing.synthetic import object_radius, render_scene
from caster_core.types import Observation, RolloutBatch

F = NDArray[np.float64]
Vec3 = tuple[float, float, float]


class FakeSimulatorConfig(PluginConfig):
    home: Vec3 = Field(default=(0.3, 0.0, 0.4), description="Tool position in W after load (m).")
    max_speed_m_s: float = Field(default=1.0, gt=0, description="Fastest the tool moves toward its target (m/s).")
    grasp_distance_m: float = Field(
        default=0.05, gt=0, description="Closing the gripper grasps the nearest movable object centre this close to the tool (m)."
    )
    contact_n_s_per_m: float = Field(
        default=50.0, ge=0,
        description="Contact force per speed of the tool, or the held object, inside an object (N per m/s).",
    )
    joint_lower: Vec3 = Field(default=(-0.2, -0.8, 0.0), description="Lower joint limits = the tool's box in W (m).")
    joint_upper: Vec3 = Field(default=(1.0, 0.8, 0.8), description="Upper joint limits = the tool's box in W (m).")

    @model_validator(mode="after")
    def _ordered_limits(self) -> FakeSimulatorConfig:
        if not all(lo < hi for lo, hi in zip(self.joint_lower, self.joint_upper, strict=True)):
            raise ValueError("joint_lower must be below joint_upper in every joint")
        return self


@dataclass(frozen=True)
class _State:
    """Everything that evolves: tool position (3,), gripper closed, index of the held object
    (-1 none) and its offset from the tool (3,), object positions (N, 3) and quaternions (N, 4)
    in scene order."""

    scene: SceneSpec
    tool: F
    closed: bool
    held: int
    offset: F
    positions: F
    quats: F


def _norm3(v: F) -> F:
    """Euclidean norm over the last axis of size 3, written out so that every row is computed
    the same way whatever the batch size."""
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2])


class FakeSimulator:
    """A toy twin with honest, restorable state.

    ``J = 3`` joints are the tool position (x, y, z) in ``W``, metres (not radians). Each frame
    the tool moves toward its target at most ``max_speed_m_s``; when the gripper target first
    exceeds 0.5 the gripper closes and grasps the nearest movable object whose centre is within
    ``grasp_distance_m``, which then moves rigidly with the tool (keeping its orientation) until
    the target drops to 0.5 or below; every other object keeps its pose. Contact force on an
    object = ``contact_n_s_per_m`` x tool speed while the tool is inside the object's radius or
    the held object overlaps it (the held object itself reports 0). Joint limits are the box
    ``joint_lower``..``joint_upper``. Rows with non-finite targets are flagged unstable and hold
    NaN. The EE orientation is the identity. Capability ``render``: a flat table with objects
    as discs (:func:`caster_core.testing.synthetic.render_scene`). Capability ``closed_loop``:
    :meth:`advance`.
    """

    def __init__(self, config: FakeSimulatorConfig) -> None:
        self.config = config
        self._state: _State | None = None
        self._lower = np.asarray(config.joint_lower, float)
        self._upper = np.asarray(config.joint_upper, float)

    # --- state ---------------------------------------------------------------------------

    @property
    def num_joints(self) -> int:
        return 3

    @property
    def object_names(self) -> tuple[str, ...]:
        if self._state is None:
            return ()
        return tuple(o.name for o in self._state.scene.objects if not o.fixed)

    def load(self, scene: SceneSpec) -> None:
        poses = np.array([o.pose for o in scene.objects], float).reshape(-1, 7)
        self._state = _State(
            scene=scene,
            tool=np.asarray(self.config.home, float),
            closed=False,
            held=-1,
            offset=np.zeros(3),
            positions=poses[:, :3],
            quats=normalize_quat(poses[:, 3:]) if len(poses) else np.zeros((0, 4)),
        )

    def _loaded(self) -> _State:
        if self._state is None:
            raise BadInputError("the simulator has no scene: call load(scene) first")
        return self._state

    def snapshot(self) -> bytes:
        s = self._loaded()
        buffer = io.BytesIO()
        np.savez(
            buffer,
            scene=np.frombuffer(s.scene.model_dump_json().encode(), np.uint8),
            tool=s.tool, closed=np.array(s.closed), held=np.array(s.held), offset=s.offset,
            positions=s.positions, quats=s.quats,
        )
        return buffer.getvalue()

    def restore(self, state: bytes) -> None:
        try:
            with np.load(io.BytesIO(state), allow_pickle=False) as data:
                self._state = _State(
                    scene=SceneSpec.model_validate_json(data["scene"].tobytes().decode()),
                    tool=data["tool"].copy(), closed=bool(data["closed"]), held=int(data["held"]),
                    offset=data["offset"].copy(), positions=data["positions"].copy(), quats=data["quats"].copy(),
                )
        except (OSError, ValueError, KeyError) as exc:
            raise BadInputError(f"not a fake simulator snapshot: {type(exc).__name__}: {exc}") from exc

    # --- rollout -------------------------------------------------------------------------

    def rollout(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        return self._run(self._loaded(), joint_targets, gripper_targets, fps)[0]

    def advance(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        """Capability ``closed_loop``: :meth:`rollout` of one trajectory (``(T, 3)``, ``(T,)``)
        whose end becomes the state (tool, gripper, held object, object positions); an
        unstable one leaves the state as it was. Exactly equal to a rollout of the pieces
        joined (the toy has no physics steps)."""
        q = np.asarray(joint_targets, float)
        g = np.asarray(gripper_targets, float)
        if q.ndim != 2 or g.ndim != 1:
            raise BadInputError(f"advance takes one trajectory: joint_targets (T, {self.num_joints}) and gripper_targets (T,), "
                                f"got shapes {q.shape} and {g.shape}")
        result, end = self._run(self._loaded(), q[None], g[None], fps)
        if not result.unstable[0]:
            self._state = end
        return result

    def _run(self, state: _State, joint_targets: F, gripper_targets: F, fps: float) -> tuple[RolloutBatch, _State]:
        """The rollout from ``state`` (not modified) and the end state of its first row."""
        q_target = np.asarray(joint_targets, float)
        g_target = np.asarray(gripper_targets, float)
        if q_target.ndim != 3 or q_target.shape[2] != self.num_joints or q_target.shape[1] < 1:
            raise BadInputError(f"joint_targets must be (B, T, {self.num_joints}) with T >= 1, got shape {q_target.shape}")
        if g_target.shape != q_target.shape[:2]:
            raise BadInputError(f"gripper_targets must have shape {q_target.shape[:2]}, got shape {g_target.shape}")
        if not (math.isfinite(fps) and fps > 0):
            raise BadInputError(f"fps must be positive and finite, got {fps}")
        unstable = ~(np.isfinite(q_target).all(axis=(1, 2)) & np.isfinite(g_target).all(axis=1))
        # Diverged rows are run as "hold still" so that nothing non-finite is computed, then blanked.
        q_target = np.where(unstable[:, None, None], state.tool, q_target)
        g_target = np.where(unstable[:, None], 0.0, g_target)
        objects, tool, peak, (closed, held, offset) = self._simulate(state, q_target, g_target, fps)
        end = replace(state, tool=tool[0, -1].copy(), closed=bool(closed[0]), held=int(held[0]), offset=offset[0].copy(),
                      positions=objects[0, -1].copy())
        movable = np.array([not o.fixed for o in state.scene.objects], bool)
        B, T = q_target.shape[:2]
        quats = np.broadcast_to(state.quats[movable], (B, T, int(movable.sum()), 4))
        object_poses = np.concatenate([objects[:, :, movable], quats], axis=-1)
        ee_poses = np.concatenate([tool, np.broadcast_to([1.0, 0.0, 0.0, 0.0], (B, T, 4))], axis=-1)
        margin = np.minimum(tool - self._lower, self._upper - tool).min(axis=(1, 2))
        peak = peak[:, movable]
        for array in (object_poses, ee_poses, tool, peak, margin):
            array[unstable] = np.nan
        batch = RolloutBatch(
            object_names=self.object_names, object_poses=object_poses, ee_poses=ee_poses, joint_positions=tool,
            peak_contact_force_n=peak, joint_limit_margin=margin, unstable=unstable,
        )
        return batch, end

    def _simulate(self, state: _State, q_target: F, g_target: F, fps: float) -> tuple[F, F, F, tuple[F, F, F]]:
        """Object positions ``(B, T, N, 3)``, tool positions ``(B, T, 3)`` and peak contact
        forces ``(B, N)`` of every scene object, from ``state`` (not modified), and each row's
        gripper at the end: closed ``(B,)``, held object ``(B,)`` and its offset ``(B, 3)``."""
        B, T = q_target.shape[:2]
        N = len(state.scene.objects)
        radius = np.array([object_radius(o.shape) for o in state.scene.objects], float)
        graspable = np.array([not o.fixed for o in state.scene.objects], bool)
        tool = np.repeat(state.tool[None], B, axis=0)
        closed = np.full(B, state.closed)
        held = np.full(B, state.held)
        offset = np.repeat(state.offset[None], B, axis=0)
        positions = np.repeat(state.positions[None], B, axis=0)
        rows = np.arange(B)
        objects_out = np.zeros((B, T, N, 3))
        tool_out = np.zeros((B, T, 3))
        peak = np.zeros((B, N))
        max_step = self.config.max_speed_m_s / fps
        for t in range(T):
            step = q_target[:, t] - tool
            distance = _norm3(step)
            scale = np.where(distance > max_step, max_step / np.where(distance > 0, distance, 1.0), 1.0)
            moved = tool + step * scale[:, None]
            speed = _norm3(moved - tool) * fps
            tool = moved
            holding = held >= 0
            positions[rows[holding], held[holding]] = tool[holding] + offset[holding]
            to_tool = _norm3(positions - tool[:, None])
            inside = to_tool < radius
            if N:
                held_index = np.where(holding, held, 0)
                held_at = positions[rows, held_index]
                overlap = _norm3(positions - held_at[:, None]) < radius + radius[held_index][:, None]
                inside |= holding[:, None] & overlap
            inside &= np.arange(N) != held[:, None]
            peak = np.maximum(peak, np.where(inside, self.config.contact_n_s_per_m * speed[:, None], 0.0))
            want = g_target[:, t] > 0.5
            held = np.where(closed & ~want, -1, held)
            if N:
                reach = np.where(graspable, to_tool, np.inf)
                nearest = np.argmin(reach, axis=1)
                grab = want & ~closed & (reach[rows, nearest] <= self.config.grasp_distance_m)
                held = np.where(grab, nearest, held)
                offset = np.where(grab[:, None], positions[rows, nearest] - tool, offset)
            closed = want
            objects_out[:, t] = positions
            tool_out[:, t] = tool
        return objects_out, tool_out, peak, (closed, held, offset)

    # --- rendering -----------------------------------------------------------------------

    def render(self, camera: str) -> Observation:
        """The scene camera ``camera`` (unknown -> BadInputError): flat table, objects at their
        current positions as discs, depth and segmentation."""
        state = self._loaded()
        return render_scene(state.scene, camera, positions_W=state.positions)


FAKE_SIMULATOR = PluginSpec(
    kind=Kind.SIMULATOR,
    name="fake_simulator",
    factory=FakeSimulator,
    config=FakeSimulatorConfig,
    capabilities=frozenset({"render", "closed_loop"}),
    summary="Test fake: a kinematic toy twin (tool position joints, grasp within 5 cm, speed-based contact force).",
)
