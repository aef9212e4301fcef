"""The ``mujoco`` Simulator: batched rollouts of joint-target trajectories in a MuJoCo twin.

Timing. Frame ``t`` of the video clock covers ``[t/fps, (t+1)/fps)``; physics step ``n`` (of
``timestep_s``) belongs to the frame its start time falls in, so frame ``t`` ends after
``e_t = round((t+1) / (fps * timestep_s))`` steps. During frame ``t`` the arm's position
actuators hold ``joint_targets[:, t]`` (clamped to the URDF limits, as a joint controller
would) and the gripper actuator holds a finger opening of ``finger_open_m * (1 - g)`` with
``g = gripper_targets[:, t]`` clipped to [0, 1]. Poses and joints are reported at the end of
each frame (time ``e_t * timestep_s``), so frame 0 already shows the first target's effect.

What :meth:`MujocoSimulator.rollout` reports, per candidate ``b``:

- ``object_poses`` ``(B, T, M, 7)``: each movable object's body frame (its ``ObjectSpec``
  frame ``O``) in ``W``;
- ``ee_poses`` ``(B, T, 7)``: the robot's TCP frame in ``W`` (``X_WB * X_BT``);
- ``joint_positions`` ``(B, T, J)``: the arm joints in the robot description's order (rad);
- ``peak_contact_force_n`` ``(B, M)``: the largest, over every physics step, of (a) the
  magnitude of the resultant contact force (normal plus friction, summed over the contact
  points) between object m and the robot's bodies, and (b) the same between object m and any
  other object k while k touches both fingers (is held). A held object's own value includes
  the grip;
- ``joint_limit_margin`` ``(B,)``: the smallest of ``q - lower`` and ``upper - q`` (rad) over
  the arm joints, taken over both the commanded targets (every frame) and the simulated joint
  positions (every physics step). A target beyond a URDF limit makes it negative even though
  the clamped actuators keep the simulated joint inside;
- ``unstable`` ``(B,)``: non-finite targets (that row is not simulated), a non-finite state or
  sensor value, a speed above ``unstable_speed_m_s`` or a spin above
  ``unstable_spin_rad_s``, or MuJoCo resetting the row after a bad
  acceleration (seen as its clock jumping back). Unstable rows hold NaN.

State. ``snapshot`` stores the scene and MuJoCo's full integration state (``mjSTATE_INTEGRATION``:
time, positions, velocities, actuator state, controls, warm start, ...), so a restore, also into
a fresh instance or one holding another scene, reproduces a rollout bit for bit. Rollouts run in
``mujoco.rollout``, one row per call, on a persistent thread pool with one ``MjData`` per thread,
each row starting from a reset ``MjData`` set to the current state and warm start, so a row's
result depends on neither its batch nor the rows run before it (also with sleep on).
"""

from __future__ import annotations

import os
import queue
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout
from numpy.typing import NDArray

from caster_core.demos import CameraStream, Recording
from caster_core.errors import BadInputError
from caster_core.geometry import normalize_quat
from caster_core.rollouts import check_rollout_targets, frame_ends
from caster_core.snapshots import pack_snapshot, unpack_snapshot
from caster_core.specs import SceneSpec
from caster_core.types import Observation, RolloutBatch
from caster_mujoco.model import BuiltModel, build_model
from caster_mujoco.specs import MujocoConfig

F = NDArray[np.float64]

_FULL = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
_INTEGRATION = int(mujoco.mjtState.mjSTATE_INTEGRATION)


def _offset(model: mujoco.MjModel, spec: int, part: int) -> int:
    """Where component ``part`` (one mjtState bit) starts inside a state vector of ``spec``."""
    return int(mujoco.mj_stateSize(model, spec & (part - 1)))


def speed_limits(model: mujoco.MjModel, linear_m_s: float, angular_rad_s: float) -> F:
    """``(nv,)`` the largest plausible speed of each degree of freedom: ``linear_m_s`` for slide
    joints and the translation of free joints, ``angular_rad_s`` for every rotation."""
    limits = np.full(model.nv, angular_rad_s)
    for joint in range(model.njnt):
        kind, dof = int(model.jnt_type[joint]), int(model.jnt_dofadr[joint])
        if kind == int(mujoco.mjtJoint.mjJNT_FREE):
            limits[dof:dof + 3] = linear_m_s
        elif kind == int(mujoco.mjtJoint.mjJNT_SLIDE):
            limits[dof] = linear_m_s
    return limits


def diverged(
    state: F, sensordata: F, expected_time: F, timestep_s: float, max_speed: F, *, time_index: int, qvel: slice
) -> NDArray[np.bool_]:
    """Rows ``(n,)`` of a rollout (``state`` ``(n, N, S)``, ``sensordata`` ``(n, N, K)``) whose
    physics diverged: a non-finite value, a speed in ``state[..., qvel]`` above ``max_speed``
    (a scalar or one limit per velocity), or a clock (``state[..., time_index]``) that is not
    ``expected_time`` ``(N,)``, which is how MuJoCo's automatic reset after a bad acceleration
    shows."""
    bad = ~np.isfinite(state).all(axis=(1, 2)) | ~np.isfinite(sensordata).all(axis=(1, 2))
    clock = np.nan_to_num(state[:, :, time_index], nan=-np.inf)
    bad |= np.abs(clock - expected_time).max(axis=1) > 0.5 * timestep_s
    speed = np.abs(np.nan_to_num(state[:, :, qvel], nan=np.inf))
    return bad | (speed > max_speed).any(axis=(1, 2))


class _Schedule:
    """The physics steps of ``T`` frames at ``fps``: ``ends`` ``(T,)`` steps done at the end of
    each frame, ``frame_of_step`` ``(N + 1,)`` the frame whose targets step n holds (the extra
    last step only lines the sensors up with the final state). ``done_s``: the time already
    simulated since load; the frames are then the next ones of the clock that starts at load,
    so that pieces of a trajectory step as the whole would."""

    def __init__(self, num_frames: int, fps: float, timestep_s: float, done_s: float = 0.0) -> None:
        done_frames = int(round(done_s * fps))
        done_steps = int(round(done_s / timestep_s))
        self.ends = frame_ends(done_frames + num_frames, fps, timestep_s)[done_frames:] - done_steps
        if self.ends[0] < 1:
            raise BadInputError(f"the twin's clock ({done_s:.4f} s) is not on the frames of {fps} fps",
                                "advance a twin on one fps from load")
        self.num_steps = int(self.ends[-1]) + 1
        frame = np.searchsorted(self.ends, np.arange(self.num_steps), side="right")
        self.frame_of_step = np.minimum(frame, num_frames - 1)


class MujocoSimulator:
    """A MuJoCo twin of a :class:`~caster_core.specs.SceneSpec` (see the module docstring)."""

    def __init__(self, config: MujocoConfig) -> None:
        self.config = config
        self._built: BuiltModel | None = None
        self._data: mujoco.MjData | None = None
        self._pool: ThreadPoolExecutor | None = None
        self._free: queue.SimpleQueue[tuple[Any, mujoco.MjData]] | None = None
        self._thread_data: list[mujoco.MjData] = []
        self._renderer: Any = None
        self._stepper: tuple[mujoco.MjModel, Any, mujoco.MjData] | None = None
        self._threads = config.num_threads or os.cpu_count() or 1

    # --- scene and state -----------------------------------------------------------------

    @property
    def object_names(self) -> tuple[str, ...]:
        """The movable objects in scene order (empty before :meth:`load`)."""
        return self._built.object_names if self._built is not None else ()

    @property
    def num_joints(self) -> int:
        """``J``, the arm joints of the scene's robot (0 before :meth:`load`)."""
        return self._built.num_joints if self._built is not None else 0

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (read it; changing it voids the plugin's guarantees)."""
        return self._require().model

    @property
    def built(self) -> BuiltModel:
        """The compiled model with the addresses the rollout reads."""
        return self._require()

    @property
    def data(self) -> mujoco.MjData:
        """The current state (after :meth:`load`, :meth:`restore` or :meth:`advance`); rollouts never change it."""
        self._require()
        assert self._data is not None
        return self._data

    def _require(self) -> BuiltModel:
        if self._built is None:
            raise BadInputError("the mujoco simulator has no scene", "call load(scene) first")
        return self._built

    def load(self, scene: SceneSpec) -> None:
        built = build_model(scene, self.config)
        data = mujoco.MjData(built.model)
        mujoco.mj_resetData(built.model, data)
        home = built.robot.home
        data.qpos[built.arm_qpos] = home
        data.qpos[built.finger_qpos] = built.gripper_open_m
        for address, angle in built.hinges.values():
            data.qpos[address] = angle
        data.ctrl[: built.num_joints] = home
        data.ctrl[built.num_joints] = built.gripper_open_m
        mujoco.mj_forward(built.model, data)
        self.close()
        self._built, self._data = built, data

    def snapshot(self) -> bytes:
        built = self._require()
        state = np.empty(mujoco.mj_stateSize(built.model, _INTEGRATION))
        mujoco.mj_getState(built.model, self.data, state, _INTEGRATION)
        return pack_snapshot(built.scene, self.config, state)

    def restore(self, state: bytes) -> None:
        scene, vector = unpack_snapshot(state, "mujoco", self.config)
        if self._built is None or self._built.scene != scene:
            self.load(scene)
        built = self._require()
        if vector.shape != (mujoco.mj_stateSize(built.model, _INTEGRATION),):
            raise BadInputError("the snapshot's state does not fit its scene's model", "was it made by another MuJoCo version?")
        mujoco.mj_setState(built.model, self.data, vector, _INTEGRATION)
        mujoco.mj_forward(built.model, self.data)

    def close(self) -> None:
        """Stop the rollout threads and free the renderer (a later rollout starts them again)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
        if self._free is not None:
            while not self._free.empty():
                self._free.get()[0].close()
        self._pool, self._free, self._thread_data = None, None, []
        self._stepper = None
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown may have torn down mujoco already
            pass

    # --- rollout -------------------------------------------------------------------------

    def rollout(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        return self._rollout(joint_targets, gripper_targets, fps, keep_states=False)[0]

    def rollout_states(self, joint_targets: F, gripper_targets: F, fps: float) -> tuple[RolloutBatch, F]:
        """:meth:`rollout` plus the full physics state ``(B, T, S)`` (``mjSTATE_FULLPHYSICS``)
        at the end of every frame, for rendering or inspection."""
        batch, states = self._rollout(joint_targets, gripper_targets, fps, keep_states=True)
        return batch, states

    def _rollout(self, joint_targets: F, gripper_targets: F, fps: float, keep_states: bool) -> tuple[RolloutBatch, F | None]:
        built = self._require()
        q, g = self._check_targets(joint_targets, gripper_targets, fps)
        out = self._simulate(q, g, fps, keep_states=keep_states)
        batch = RolloutBatch(
            object_names=built.object_names,
            object_poses=out["object_poses"],
            ee_poses=out["ee_poses"],
            joint_positions=out["joint_positions"],
            peak_contact_force_n=out["peak_contact_force_n"],
            joint_limit_margin=out["joint_limit_margin"],
            unstable=out["unstable"],
        )
        return batch, out.get("states")

    def _check_targets(self, joint_targets: F, gripper_targets: F, fps: float) -> tuple[F, F]:
        return check_rollout_targets(joint_targets, gripper_targets, fps, self._require().robot.arm_joints)

    def controls(self, joint_targets: F, gripper_targets: F, fps: float) -> F:
        """The per-step actuator controls ``(B, N + 1, nu)`` a rollout of these targets feeds
        ``mujoco.rollout`` (arm joint targets in rad, then the finger opening in m), ``N`` being
        the physics steps of the ``T`` frames plus one step that lines the sensors up with the
        last state."""
        q, g = self._check_targets(joint_targets, gripper_targets, fps)
        return self._controls(q, g, _Schedule(q.shape[1], float(fps), self.model.opt.timestep))

    def initial_state(self) -> tuple[F, F]:
        """The current state as ``mujoco.rollout`` takes it: the ``mjSTATE_FULLPHYSICS`` vector
        ``(S,)`` and the warm start ``(nv,)``."""
        built = self._require()
        state = np.empty(mujoco.mj_stateSize(built.model, _FULL))
        mujoco.mj_getState(built.model, self.data, state, _FULL)
        return state, self.data.qacc_warmstart.copy()

    def _controls(self, q: F, g: F, schedule: _Schedule) -> F:
        built = self._require()
        J = built.num_joints
        control = np.zeros((q.shape[0], schedule.num_steps, built.model.nu))
        control[:, :, :J] = q[:, schedule.frame_of_step]
        control[:, :, J] = built.gripper_open_m * (1.0 - np.clip(g[:, schedule.frame_of_step], 0.0, 1.0))
        return control

    def _ensure_pool(self) -> None:
        if self._free is not None:
            return
        model = self._require().model
        threads = max(1, self._threads)
        self._thread_data = [mujoco.MjData(model) for _ in range(threads)]
        self._free = queue.SimpleQueue()
        for data in self._thread_data:
            self._free.put((mj_rollout.Rollout(nthread=0), data))
        self._pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="caster-mujoco") if threads > 1 else None

    def _run_rows(self, model: mujoco.MjModel, initial: F, warmstart: F, control: F, nstep: int) -> tuple[F, F]:
        """``mujoco.rollout`` of each row of ``control`` ``(n, nstep, nu)`` from ``initial`` and
        ``warmstart``, on the pool's threads: states ``(n, nstep, S)`` and sensordata ``(n,
        nstep, K)``. Every row runs on an ``MjData`` reset just before it: MuJoCo's sleep state
        is not part of the state vector a rollout sets, so without the reset a row would
        depend on the rows the same data ran before it. ``mujoco.rollout`` releases the GIL."""
        assert self._free is not None
        n = control.shape[0]
        state = np.empty((n, nstep, initial.shape[0]))
        sensordata = np.empty((n, nstep, model.nsensordata))
        start, warm = initial[None], warmstart[None]

        def row(k: int) -> None:
            runner, data = self._free.get()
            try:
                mujoco.mj_resetData(model, data)
                runner.rollout(model, data, start, control[k:k + 1], initial_warmstart=warm, nstep=nstep,
                               state=state[k:k + 1], sensordata=sensordata[k:k + 1])
            finally:
                self._free.put((runner, data))

        if self._pool is None:
            for k in range(n):
                row(k)
        else:
            list(self._pool.map(row, range(n)))
        return state, sensordata

    def _blank(self, B: int, T: int, finite: NDArray[np.bool_], keep_states: bool) -> dict[str, Any]:
        """What a rollout of ``B`` rows of ``T`` frames reports before any row is simulated."""
        built = self._require()
        M, J = len(built.object_names), built.num_joints
        out: dict[str, Any] = {
            "object_poses": np.full((B, T, M, 7), np.nan),
            "ee_poses": np.full((B, T, 7), np.nan),
            "joint_positions": np.full((B, T, J), np.nan),
            "peak_contact_force_n": np.full((B, M), np.nan),
            "joint_limit_margin": np.full(B, np.nan),
            "unstable": ~finite,
        }
        if keep_states:
            out["states"] = np.full((B, T, mujoco.mj_stateSize(built.model, _FULL)), np.nan)
        return out

    def _simulate(self, q: F, g: F, fps: float, keep_states: bool = False) -> dict[str, Any]:
        built = self._require()
        model = built.model
        B, T, _ = q.shape
        schedule = _Schedule(T, float(fps), model.opt.timestep)
        finite = np.isfinite(q).all(axis=(1, 2)) & np.isfinite(g).all(axis=1)
        out = self._blank(B, T, finite, keep_states)
        rows = np.flatnonzero(finite)
        if rows.size == 0:
            return out
        initial, warmstart = self.initial_state()
        self._ensure_pool()
        for start in range(0, rows.size, self.config.rows_per_call):
            chunk = rows[start:start + self.config.rows_per_call]
            control = self._controls(q[chunk], g[chunk], schedule)
            state, sensordata = self._run_rows(model, initial, warmstart, control, schedule.num_steps)
            self._fill(out, chunk, q[chunk], state, sensordata, schedule, initial, keep_states)
        return out

    def _fill(self, out: dict[str, Any], chunk: NDArray[np.int64], q: F, state: F, sensordata: F, schedule: _Schedule,
              initial: F, keep_states: bool) -> NDArray[np.bool_]:
        """Write rows ``chunk`` of ``out`` from their physics: ``state`` ``(n, N + 1, S)`` after
        each step and ``sensordata`` ``(n, N + 1, K)`` before it, from ``initial``, under joint
        targets ``q`` ``(n, T, J)``. Returns which rows diverged (flagged unstable)."""
        built = self._require()
        model = built.model
        n, T = q.shape[:2]
        M = len(built.object_names)
        time_off = _offset(model, _FULL, int(mujoco.mjtState.mjSTATE_TIME))
        qpos_off = _offset(model, _FULL, int(mujoco.mjtState.mjSTATE_QPOS))
        qvel_off = _offset(model, _FULL, int(mujoco.mjtState.mjSTATE_QVEL))
        frames_state = schedule.ends - 1  # state[n] is recorded after step n + 1
        frames_sensor = schedule.ends  # sensordata[n] is computed from the state before step n + 1
        expected_time = initial[time_off] + model.opt.timestep * np.arange(1, schedule.num_steps + 1)
        max_speed = speed_limits(model, self.config.unstable_speed_m_s, self.config.unstable_spin_rad_s)
        qpos = state[:, frames_state, qpos_off:qpos_off + model.nq]
        sensors = sensordata[:, frames_sensor]
        bad = diverged(
            state, sensordata, expected_time, model.opt.timestep, max_speed,
            time_index=time_off, qvel=slice(qvel_off, qvel_off + model.nv),
        )
        # --- poses and joints at the end of each frame
        objects = np.zeros((n, T, M, 7))
        for m, (address, sensor) in enumerate(zip(built.object_qpos, built.object_sensor)):
            objects[:, :, m] = qpos[..., address:address + 7] if address >= 0 else sensors[..., sensor:sensor + 7]
        objects[..., 3:] = normalize_quat(objects[..., 3:])
        ee = sensors[..., built.tcp_sensor:built.tcp_sensor + 7].copy()
        ee[..., 3:] = normalize_quat(ee[..., 3:])
        joints = qpos[..., built.arm_qpos]
        # --- contact forces over every step
        peak = self._peak_forces(built, sensordata)
        # --- joint limits over targets (every frame) and simulated joints (every step)
        reached = state[:, :, qpos_off + built.arm_qpos]
        margin = np.minimum(
            np.minimum(q - built.lower, built.upper - q).min(axis=(1, 2)),
            np.minimum(reached - built.lower, built.upper - reached).min(axis=(1, 2)),
        )
        ok = ~bad
        good_rows = chunk[ok]
        out["object_poses"][good_rows] = objects[ok]
        out["ee_poses"][good_rows] = ee[ok]
        out["joint_positions"][good_rows] = joints[ok]
        out["peak_contact_force_n"][good_rows] = peak[ok]
        out["joint_limit_margin"][good_rows] = margin[ok]
        out["unstable"][chunk[bad]] = True
        if keep_states:
            out["states"][good_rows] = state[ok][:, frames_state]
        return bad

    def advance(self, joint_targets: F, gripper_targets: F, fps: float) -> RolloutBatch:
        """Capability ``closed_loop``: :meth:`rollout` of one trajectory (``(T, J)`` rad, ``(T,)``
        in [0, 1]) whose end becomes the current state (:class:`~caster_core.protocols.ClosedLoopSimulator`).

        The frames are the next ones of the clock that starts at load (the physics steps of
        frame ``t`` of a piece are those of frame ``k + t`` of one whole rollout, ``k`` the
        frames already advanced), so advancing in pieces reproduces a whole rollout's states
        bit for bit: the piece's steps run in ``mujoco.rollout`` from the current state and warm
        start, and the ``MjData`` they end in (state, warm start, controls) becomes the twin's.
        The returned frames are exactly :meth:`rollout`'s for the same targets from the same
        state: the step after the last frame, which rollout also records, is taken on a copy.
        An unstable piece (non-finite targets, divergence) leaves the state unchanged. With
        ``sleep`` on, sleeping bodies wake at every piece (their sleep is not part of the state)."""
        built = self._require()
        model = built.model
        q_in, g_in = np.asarray(joint_targets, dtype=np.float64), np.asarray(gripper_targets, dtype=np.float64)
        if q_in.ndim != 2 or g_in.ndim != 1:
            raise BadInputError(f"advance takes one trajectory: joint_targets (T, {built.num_joints}) and gripper_targets (T,), "
                                f"got shapes {q_in.shape} and {g_in.shape}", "rollout takes batches")
        q, g = self._check_targets(q_in[None], g_in[None], fps)
        T = q.shape[1]
        finite = bool(np.isfinite(q).all() and np.isfinite(g).all())
        out = self._blank(1, T, np.array([finite]), keep_states=False)
        if finite:
            schedule = _Schedule(T, float(fps), model.opt.timestep, done_s=float(self.data.time))
            control = self._controls(q, g, schedule)
            steps = schedule.num_steps - 1
            initial, warmstart = self.initial_state()
            if self._stepper is None or self._stepper[0] is not model:
                self._stepper = (model, mj_rollout.Rollout(nthread=0), mujoco.MjData(model))
            _, runner, data = self._stepper
            mujoco.mj_resetData(model, data)
            state = np.empty((1, steps, initial.shape[0]))
            sensordata = np.empty((1, steps, model.nsensordata))
            runner.rollout(model, data, initial[None], control[:, :steps], initial_warmstart=warmstart[None], nstep=steps,
                           state=state, sensordata=sensordata)
            end = np.empty(mujoco.mj_stateSize(model, _INTEGRATION))
            mujoco.mj_getState(model, data, end, _INTEGRATION)
            # the step after the last frame, as rollout records it (on the data, whose end is kept in `end`)
            data.ctrl[:] = control[0, steps]
            mujoco.mj_step(model, data)
            extra = np.empty(initial.shape[0])
            mujoco.mj_getState(model, data, extra, _FULL)
            state = np.concatenate([state, extra[None, None]], axis=1)
            sensordata = np.concatenate([sensordata, data.sensordata.copy()[None, None]], axis=1)
            bad = self._fill(out, np.array([0]), q, state, sensordata, schedule, initial, keep_states=False)
            if not bad[0]:
                mujoco.mj_setState(model, self.data, end, _INTEGRATION)
                mujoco.mj_forward(model, self.data)
        return RolloutBatch(object_names=built.object_names, object_poses=out["object_poses"], ee_poses=out["ee_poses"],
                            joint_positions=out["joint_positions"], peak_contact_force_n=out["peak_contact_force_n"],
                            joint_limit_margin=out["joint_limit_margin"], unstable=out["unstable"])

    @staticmethod
    def _peak_forces(built: BuiltModel, sensordata: F) -> F:
        """``(n, M)`` peak over steps of the direct (robot) and indirect (held object) contact
        force on each object, from sensordata ``(n, N, S)``."""
        M = len(built.object_names)
        n = sensordata.shape[0]
        if M == 0:
            return np.zeros((n, 0))

        def norm3(adr: int) -> F:
            v = sensordata[:, :, adr:adr + 3]
            return np.sqrt(np.einsum("ijk,ijk->ij", v, v))

        direct = np.stack([norm3(int(a)) for a in built.robot_force], axis=2)  # (n, N, M)
        peak = direct.max(axis=1)
        if M > 1:
            found = sensordata[:, :, built.finger_found]  # (n, N, M, 2)
            held = (found > 0).all(axis=3)  # (n, N, M)
            for m in range(M):
                for k in range(M):
                    if k == m:
                        continue
                    via = np.where(held[:, :, k], norm3(int(built.pair_force[m, k])), 0.0)
                    peak[:, m] = np.maximum(peak[:, m], via.max(axis=1))
        return peak

    def record(self, joint_targets: F, gripper_targets: F, fps: float, cameras: Sequence[str], stride: int) -> Recording:
        """Capability ``record``: :meth:`rollout` of one trajectory (``(T, J)``, ``(T,)``) with
        what a teleoperation logs. ``joint_torques`` are the arm actuators' forces (N m) at the
        end of each frame, under that frame's controls; ``gripper_width`` the distance between
        the fingers (m); every ``stride``-th frame from frame 0, each camera's RGB, depth and
        segmentation (as :meth:`render`). Raises :class:`BadInputError` when the trajectory is
        unstable."""
        if int(stride) < 1:
            raise BadInputError(f"record: stride must be >= 1, got {stride}", "1 records every frame")
        built = self._require()
        q = np.asarray(joint_targets, dtype=np.float64)[None]
        g = np.asarray(gripper_targets, dtype=np.float64)[None]
        batch, states = self.rollout_states(q, g, fps)
        if bool(batch.unstable[0]):
            raise BadInputError("the trajectory is unstable in the twin; there is nothing to record", "check the targets")
        model, J, T = built.model, built.num_joints, q.shape[1]
        data = mujoco.MjData(model)
        control = self._controls(*self._check_targets(q, g, fps), _Schedule(T, float(fps), model.opt.timestep))
        frame_end = frame_ends(T, float(fps), model.opt.timestep) - 1  # the step whose controls held at each frame's end
        torques, width = np.empty((T, J)), np.empty(T)
        recorded = np.arange(0, T, int(stride))
        renderer = self._scene_renderer()
        shots: dict[str, list[Observation]] = {name: [] for name in cameras}
        for t in range(T):
            mujoco.mj_setState(model, data, states[0, t], _FULL)
            data.ctrl[:] = control[0, frame_end[t]]
            mujoco.mj_forward(model, data)
            torques[t] = data.actuator_force[:J]
            width[t] = float(np.sum(data.qpos[built.finger_qpos]))
            if t % int(stride) == 0:
                for name in cameras:
                    shots[name].append(renderer.render(data, name))
        streams, segmentation = [], {}
        for name, frames in shots.items():
            first = frames[0]
            streams.append(CameraStream(name, recorded, np.stack([f.rgb for f in frames]), np.stack([f.depth for f in frames]),
                                        first.intrinsics, first.X_WC))
            segmentation[name] = np.stack([f.segmentation for f in frames])
        order = tuple(built.labels[i] for i in sorted(built.labels))
        return Recording(rollout=batch, joint_torques=torques, gripper_width=width, cameras=tuple(streams),
                         segmentation=segmentation, labels_order=order)

    # --- rendering -----------------------------------------------------------------------

    def render(self, camera: str) -> Observation:
        """RGB, depth (metres along the optical axis, 0 where nothing is hit) and per-object
        segmentation (scene object index + 1, 0 for robot, table and background) of the
        current state from the scene camera ``camera``."""
        return self._scene_renderer().render(self.data, camera)

    def render_poses(
        self,
        camera: str,
        object_poses: F,
        robot_q: F | None = None,
        *,
        with_depth: bool = True,
        with_segmentation: bool = True,
    ) -> tuple[NDArray[np.uint8], NDArray[np.float32] | None, NDArray[np.int32] | None]:
        """Capability ``pose_render``: frames of the scene with the movable objects placed at
        ``object_poses`` ``(T, M, 7)`` (``X_WO`` in ``W``, in :attr:`object_names` order), the
        arm at ``robot_q`` ``(J,)`` rad (``None``: as in the current state) and fixed objects
        where the scene puts them. Returns RGB ``uint8 (T, H, W, 3)``, depth ``float32
        (T, H, W)`` m and segmentation ``int32 (T, H, W)`` (as :meth:`render`); pass
        ``with_depth=False`` / ``with_segmentation=False`` to skip those passes (``None`` is
        returned in their place). Kinematic only: no physics runs and the state is unchanged."""
        return self._scene_renderer().render_poses(
            self.data, camera, object_poses, robot_q, with_depth=with_depth, with_segmentation=with_segmentation
        )

    def render_rollout(
        self, joint_targets: F, gripper_targets: F, fps: float, camera: str
    ) -> NDArray[np.uint8]:
        """RGB frames ``uint8 (T, H, W, 3)`` of one candidate, ``joint_targets`` ``(T, J)`` and
        ``gripper_targets`` ``(T,)``, from ``camera``, each at the end of its frame. Raises
        :class:`~caster_core.errors.BadInputError` when the candidate is unstable."""
        q = np.asarray(joint_targets, dtype=np.float64)[None]
        g = np.asarray(gripper_targets, dtype=np.float64)[None]
        batch, states = self.rollout_states(q, g, fps)
        if bool(batch.unstable[0]):
            raise BadInputError("the trajectory is unstable in the twin; there is nothing to render", "check the targets")
        return self._scene_renderer().render_states(states[0], camera)

    def save_rollout_video(
        self, path: str | os.PathLike[str], joint_targets: F, gripper_targets: F, fps: float, camera: str
    ) -> NDArray[np.uint8]:
        """:meth:`render_rollout` written to ``path`` as an mp4 at ``fps``; returns the frames."""
        from caster_core.videofile import write_mp4

        frames = self.render_rollout(joint_targets, gripper_targets, fps, camera)
        write_mp4(path, frames, fps)
        return frames

    def _scene_renderer(self) -> Any:
        from caster_mujoco.rendering import SceneRenderer

        built = self._require()
        if self._renderer is None or self._renderer.built is not built:
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = SceneRenderer(built, self.config)
        return self._renderer
