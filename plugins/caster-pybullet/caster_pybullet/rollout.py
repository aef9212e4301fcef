"""One rollout row in a Bullet world, and the worker processes that run many.

Clock. Frame ``t`` of the video clock covers ``[t/fps, (t+1)/fps)``; it ends after
``e_t = round((t+1) / (fps * timestep_s))`` physics steps. During frame ``t`` the arm motors
hold ``joint_targets[t]`` (clamped to the URDF limits) and the fingers an opening of
``finger_open_m * (1 - clip(g_t, 0, 1))``. Poses and joints are read at the end of each frame.

Forces. After every step, the contact points between the robot and everything are summed per
object into one resultant (normal force along the contact normal plus the two friction
forces); an object touching both fingers is held, and the resultant between a held object
and every other object counts for that other object too. ``peak_contact_force_n`` is the
largest over the steps.

Rows. Each row is simulated in a freshly built world (:meth:`PhysicsWorld.build`) set to the
start state, so a row's result depends on its targets and the state only: not on the batch,
the process or what ran before. Rows of a batch are split into contiguous chunks, one per
worker process (``spawn``); a batch of one row runs in the calling process.
"""

from __future__ import annotations

import atexit
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.geometry import normalize_quat
from caster_core.rollouts import frame_ends
from caster_pybullet.bullet import pb
from caster_pybullet.plan import ScenePlan
from caster_pybullet.specs import PybulletConfig
from caster_pybullet.world import PhysicsWorld

F = NDArray[np.float64]


def _resultant(points: list[Any]) -> float:
    """The magnitude (N) of the summed contact force of Bullet contact points (normal force
    along the normal on body B plus the two friction forces)."""
    x = y = z = 0.0
    for p in points:
        n, f1, d1, f2, d2 = p[9], p[10], p[11], p[12], p[13]
        x += n * p[7][0] + f1 * d1[0] + f2 * d2[0]
        y += n * p[7][1] + f1 * d1[1] + f2 * d2[1]
        z += n * p[7][2] + f1 * d1[2] + f2 * d2[2]
    return math.sqrt(x * x + y * y + z * z)


def simulate_row(world: PhysicsWorld, state: F, q: F, g: F, fps: float) -> dict[str, Any]:
    """One row: ``q`` ``(T, J)`` rad and ``g`` ``(T,)`` from ``state``. Returns the row's
    ``object_poses (T, M, 7)``, ``ee_poses (T, 7)``, ``joint_positions (T, J)``,
    ``peak_contact_force_n (M,)``, ``joint_limit_margin`` and ``unstable``."""
    T, J = q.shape
    M = len(world.plan.object_names)
    nan = {
        "object_poses": np.full((T, M, 7), np.nan), "ee_poses": np.full((T, 7), np.nan),
        "joint_positions": np.full((T, J), np.nan), "peak_contact_force_n": np.full(M, np.nan),
        "joint_limit_margin": np.nan, "unstable": True,
    }
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(g))):
        return nan
    config = world.config
    ends = frame_ends(T, fps, config.timestep_s)
    world.build()
    world.set_state(state)
    c, robot = world.client, world.robot
    finger_links = set(world.fingers)
    opening = world.plan.robot.finger_open_m * (1.0 - np.clip(g, 0.0, 1.0))
    objects = np.zeros((T, M, 7))
    ee = np.zeros((T, 7))
    joints = np.zeros((T, J))
    peak = np.zeros(M)
    margin = float(np.minimum(q - world.lower, world.upper - q).min())
    lower, upper, arm = world.lower.tolist(), world.upper.tolist(), world.arm
    slot = world.slot
    step = 0
    for t in range(T):
        world.command(q[t], float(opening[t]))
        while step < ends[t]:
            pb.stepSimulation(physicsClientId=c)
            step += 1
            for k, state in enumerate(pb.getJointStates(robot, arm, physicsClientId=c)):
                if state[0] - lower[k] < margin or upper[k] - state[0] < margin:
                    margin = min(state[0] - lower[k], upper[k] - state[0])
            if M == 0:
                continue
            by_object: dict[int, list[Any]] = {}
            touching: dict[int, set[int]] = {}
            for point in pb.getContactPoints(bodyA=robot, physicsClientId=c):
                m = slot.get((point[2], point[4]))
                if m is None:
                    continue
                by_object.setdefault(m, []).append(point)
                if point[3] in finger_links:
                    touching.setdefault(m, set()).add(point[3])
            for m, points in by_object.items():
                peak[m] = max(peak[m], _resultant(points))
            for k, fingers in touching.items():
                if len(fingers) < 2:
                    continue
                uid, link = next(key for key, value in slot.items() if value == k)
                via: dict[int, list[Any]] = {}
                for point in pb.getContactPoints(bodyA=uid, linkIndexA=link, physicsClientId=c):
                    m = slot.get((point[2], point[4]))
                    if m is not None and m != k:
                        via.setdefault(m, []).append(point)
                for m, points in via.items():
                    peak[m] = max(peak[m], _resultant(points))
        objects[t] = world.object_poses()
        ee[t] = world.tcp_pose()
        joints[t] = world.arm_positions()
        linear, angular = world.object_speeds()
        spin = np.abs(world.robot_velocities()[:J])
        finite = np.all(np.isfinite(objects[t])) and np.all(np.isfinite(ee[t])) and np.all(np.isfinite(joints[t]))
        if (not finite or np.any(linear > config.unstable_speed_m_s) or np.any(angular > config.unstable_spin_rad_s)
                or np.any(spin > config.unstable_spin_rad_s) or not np.isfinite(peak).all()):
            return nan
    objects[..., 3:] = normalize_quat(objects[..., 3:])
    ee[..., 3:] = normalize_quat(ee[..., 3:])
    return {"object_poses": objects, "ee_poses": ee, "joint_positions": joints, "peak_contact_force_n": peak,
            "joint_limit_margin": margin, "unstable": False}


# --- worker processes --------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _worker_world(plan: ScenePlan, config_json: str) -> PhysicsWorld:
    key = (plan.scene_json, config_json)
    if _WORKER.get("key") != key:
        if "client" not in _WORKER:
            _WORKER["client"] = pb.connect(pb.DIRECT)
        _WORKER["world"] = PhysicsWorld(_WORKER["client"], plan, PybulletConfig.model_validate_json(config_json))
        _WORKER["key"] = key
    return _WORKER["world"]


def run_chunk(plan: ScenePlan, config_json: str, state: F, q: F, g: F, fps: float) -> list[dict[str, Any]]:
    """Rows ``q`` ``(n, T, J)``, ``g`` ``(n, T)`` in this process's world of ``plan``."""
    world = _worker_world(plan, config_json)
    return [simulate_row(world, state, q[i], g[i], fps) for i in range(q.shape[0])]


_POOLS: dict[int, ProcessPoolExecutor] = {}


def pool(processes: int) -> ProcessPoolExecutor:
    """The shared pool of ``processes`` workers (started on first use, stopped at exit)."""
    if processes not in _POOLS:
        _POOLS[processes] = ProcessPoolExecutor(max_workers=processes, mp_context=multiprocessing.get_context("spawn"))
    return _POOLS[processes]


@atexit.register
def _shutdown() -> None:
    for executor in _POOLS.values():
        executor.shutdown(wait=False, cancel_futures=True)
    _POOLS.clear()


def process_count(config: PybulletConfig) -> int:
    return config.num_processes or os.cpu_count() or 1
