"""Throughput of the ``mujoco`` and ``pybullet`` simulators' full evaluation paths against raw stepping.

The plugin path is what evaluating a batch of candidates costs the pipeline: decision vectors
of the core's end-effector spline parameterization (``B`` candidates scattered around a
pick-and-place path over the tiny scene's block) -> inverse kinematics to joint targets on the
video clock (:meth:`caster_core.trajectory.TrajectoryParameterization.joint_targets`) ->
``MujocoSimulator.rollout`` (batched physics, object poses, TCP poses, peak contact forces,
joint-limit margins, stability flags). The raw path is ``mujoco.rollout`` of the same compiled
model (contact sensors included), the same batch, horizon, start state and thread count, with
the controls precomputed and nothing read back. Steps are physics steps (``B`` x steps per
candidate); each path is timed ``--repeats`` times, alternating, and the fastest run counts.

The ``pybullet`` part does the same with ``PybulletSimulator.rollout`` (rows spread over
``--threads`` worker processes, each row in a freshly built world, contact forces read after
every step) against raw PyBullet stepping of the same scene in the same number of processes:
each process builds the world once, and per candidate puts back the start with
``restoreState`` of an in-memory snapshot, sets the arm and finger motors to the precomputed
targets each frame and calls ``stepSimulation``, reading nothing back. Its batch is
``--pybullet-batch`` (Bullet steps about a tenth as fast as MuJoCo here).

Prints readable lines, then as its last line one JSON object with ``plugin_steps_per_s``,
``raw_steps_per_s`` and ``ratio`` (plugin / raw; the target is >= 0.7) of MuJoCo and the same
three prefixed ``pybullet_`` (either part alone with ``--engine``).

    .venv/bin/python benchmarks/rollout_throughput.py [--batch 64] [--frames 121] [--threads N]
        [--engine both|mujoco|pybullet] [--pybullet-batch 16]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from caster_core.geometry import compose_poses
from caster_core.kinematics import RobotKinematics
from caster_core.testing.fixtures import tiny_scene
from caster_core.trajectory import EESpline, GripperSchedule, TrajectoryParameterization

FPS = 24.0
CONTROL_POINTS = 8


def candidates(parameterization: TrajectoryParameterization, kinematics: RobotKinematics, X_WB: np.ndarray,
               batch: int, seed: int) -> np.ndarray:
    """``(B, D)`` decision vectors around a pick-and-place of the block: home, above the block,
    down, lift, over the bowl, down, up; the gripper closes at 1.5 s and opens at 4 s."""
    scene = tiny_scene()
    X_WT_home = compose_poses(X_WB, kinematics.tcp_pose(kinematics.home))
    block = np.array(next(o for o in scene.objects if o.name == "block").pose[:3])
    bowl = np.array(next(o for o in scene.objects if o.name == "bowl").pose[:3])
    points = np.array([X_WT_home[:3], block + [0, 0, 0.15], block, block, block + [0, 0, 0.15],
                       bowl + [0, 0, 0.20], bowl + [0, 0, 0.10], bowl + [0, 0, 0.20]])
    poses = np.concatenate([points, np.repeat(X_WT_home[None, 3:], CONTROL_POINTS, axis=0)], axis=1)
    seed_vector = parameterization.encode(EESpline.from_poses(poses, parameterization.duration_s),
                                          GripperSchedule(1.5, 4.0, parameterization.gripper_ramp_s))
    scale = np.concatenate([np.tile([0.02, 0.02, 0.02, 0.05, 0.05, 0.1], CONTROL_POINTS), [0.1, 0.1]])
    rng = np.random.default_rng(seed)
    return parameterization.bounds.clip(seed_vector + scale * rng.standard_normal((batch, parameterization.dimension)))


def cpu_name() -> str:
    """The CPU model (from /proc/cpuinfo on Linux), else what the platform module says."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def mujoco_part(args: argparse.Namespace, threads: int) -> dict[str, float]:
    import mujoco
    from mujoco import rollout as mj_rollout

    import caster_mujoco  # noqa: F401 - sets MUJOCO_GL before mujoco is imported
    from caster_mujoco.simulator import MujocoSimulator
    from caster_mujoco.specs import MujocoConfig

    scene = tiny_scene()
    simulator = MujocoSimulator(MujocoConfig(num_threads=threads))
    simulator.load(scene)
    kinematics = RobotKinematics.load(simulator.built.robot)
    X_WB = np.asarray(scene.robot.base_pose, float)
    parameterization = TrajectoryParameterization.over_table(
        CONTROL_POINTS, table_center_xy=scene.table.center, table_size_xy=scene.table.size,
        table_height_m=scene.table.height, num_frames=args.frames, fps=FPS,
    )
    vectors = candidates(parameterization, kinematics, X_WB, args.batch, args.seed)

    def plugin_path() -> tuple[float, object]:
        start = time.perf_counter()
        plan = parameterization.joint_targets(vectors, kinematics, X_WB, kinematics.home)
        batch = simulator.rollout(plan.joint_targets, plan.gripper_targets, FPS)
        return time.perf_counter() - start, (plan, batch)

    _, (plan, batch) = plugin_path()  # warm-up: starts the thread pool, fills caches
    model = simulator.model
    controls = simulator.controls(plan.joint_targets, plan.gripper_targets, FPS)
    initial, warmstart = simulator.initial_state()
    steps = controls.shape[0] * controls.shape[1]
    datas = [mujoco.MjData(model) for _ in range(threads)]
    raw_pool = mj_rollout.Rollout(nthread=threads if threads > 1 else 0)
    initial_states = np.repeat(initial[None], args.batch, axis=0)
    warmstarts = np.repeat(warmstart[None], args.batch, axis=0)

    def raw_path() -> float:
        start = time.perf_counter()
        raw_pool.rollout(model, datas, initial_states, controls, initial_warmstart=warmstarts, nstep=controls.shape[1])
        return time.perf_counter() - start

    raw_path()
    plugin_times, raw_times, ik_times = [], [], []
    for _ in range(args.repeats):
        plugin_times.append(plugin_path()[0])
        raw_times.append(raw_path())
        start = time.perf_counter()
        parameterization.joint_targets(vectors, kinematics, X_WB, kinematics.home)
        ik_times.append(time.perf_counter() - start)
    raw_pool.close()
    simulator.close()

    plugin_rate, raw_rate = steps / min(plugin_times), steps / min(raw_times)
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores; "
          f"mujoco {mujoco.__version__}, {threads} rollout threads")
    print(f"batch {args.batch} x {controls.shape[1]} physics steps of {model.opt.timestep * 1e3:.1f} ms "
          f"({args.frames} frames at {FPS:g} fps), {len(batch.object_names)} objects, "
          f"{int(batch.unstable.sum())} unstable, IK solved {int(plan.ik_success.sum())}/{args.batch}")
    print(f"plugin path (spline -> IK -> rollout -> forces, poses): best {min(plugin_times):.3f} s of "
          f"{args.repeats}, of which IK {min(ik_times):.3f} s -> {plugin_rate:,.0f} steps/s")
    print(f"raw mujoco.rollout, precomputed controls: best {min(raw_times):.3f} s -> {raw_rate:,.0f} steps/s")
    return {"plugin_steps_per_s": round(plugin_rate, 1), "raw_steps_per_s": round(raw_rate, 1),
            "ratio": round(plugin_rate / raw_rate, 4)}


_RAW: dict[str, Any] = {}


def raw_bullet_chunk(plan: Any, config_json: str, state: np.ndarray, q: np.ndarray, opening: np.ndarray,
                     ends: np.ndarray) -> float:
    """Raw Bullet stepping of rows ``q`` ``(n, T, J)`` with finger openings ``(n, T)`` in this
    worker process; returns the seconds spent (the world is built once per process)."""
    from caster_pybullet.bullet import pb
    from caster_pybullet.specs import PybulletConfig
    from caster_pybullet.world import PhysicsWorld

    if _RAW.get("key") != plan.scene_json:
        client = pb.connect(pb.DIRECT)
        world = PhysicsWorld(client, plan, PybulletConfig.model_validate_json(config_json))
        world.set_state(state)
        _RAW.update(key=plan.scene_json, world=world, saved=pb.saveState(physicsClientId=client))
    world, saved = _RAW["world"], _RAW["saved"]
    c, robot, arm, fingers = world.client, world.robot, world.arm, world.fingers
    J = len(arm)
    start = time.perf_counter()
    for b in range(q.shape[0]):
        pb.restoreState(saved, physicsClientId=c)
        step = 0
        for t in range(q.shape[1]):
            pb.setJointMotorControlArray(robot, arm, pb.POSITION_CONTROL, targetPositions=list(q[b, t]),
                                         forces=list(world.effort), positionGains=[0.3] * J, physicsClientId=c)
            pb.setJointMotorControlArray(robot, fingers, pb.POSITION_CONTROL, targetPositions=[float(opening[b, t])] * 2,
                                         forces=[35.0, 35.0], physicsClientId=c)
            while step < ends[t]:
                pb.stepSimulation(physicsClientId=c)
                step += 1
    return time.perf_counter() - start


def pybullet_part(args: argparse.Namespace, processes: int) -> dict[str, float]:
    import pybullet

    from caster_core.rollouts import frame_ends
    from caster_pybullet.simulator import PybulletSimulator
    from caster_pybullet.specs import PybulletConfig

    scene = tiny_scene()
    config = PybulletConfig(num_processes=processes)
    simulator = PybulletSimulator(config)
    simulator.load(scene)
    kinematics = RobotKinematics.load(simulator.plan.robot)
    X_WB = np.asarray(scene.robot.base_pose, float)
    parameterization = TrajectoryParameterization.over_table(
        CONTROL_POINTS, table_center_xy=scene.table.center, table_size_xy=scene.table.size,
        table_height_m=scene.table.height, num_frames=args.frames, fps=FPS,
    )
    batch_size = args.pybullet_batch
    vectors = candidates(parameterization, kinematics, X_WB, batch_size, args.seed)

    def plugin_path() -> tuple[float, object]:
        start = time.perf_counter()
        plan = parameterization.joint_targets(vectors, kinematics, X_WB, kinematics.home)
        batch = simulator.rollout(plan.joint_targets, plan.gripper_targets, FPS)
        return time.perf_counter() - start, (plan, batch)

    _, (plan, batch) = plugin_path()  # warm-up: starts the worker processes
    ends = frame_ends(args.frames, FPS, config.timestep_s)
    steps = batch_size * int(ends[-1])
    q = np.clip(plan.joint_targets, simulator.world.lower, simulator.world.upper)
    opening = simulator.plan.robot.finger_open_m * (1.0 - np.clip(plan.gripper_targets, 0.0, 1.0))
    chunks = np.array_split(np.arange(batch_size), processes)
    executor = ProcessPoolExecutor(max_workers=processes, mp_context=multiprocessing.get_context("spawn"))
    config_json = config.model_dump_json()

    def raw_path() -> float:
        start = time.perf_counter()
        futures = [executor.submit(raw_bullet_chunk, simulator.plan, config_json, simulator.state, q[c], opening[c], ends)
                   for c in chunks]
        for future in futures:
            future.result()
        return time.perf_counter() - start

    raw_path()
    plugin_times, raw_times = [], []
    for _ in range(args.repeats):
        plugin_times.append(plugin_path()[0])
        raw_times.append(raw_path())
    executor.shutdown()
    simulator.close()
    plugin_rate, raw_rate = steps / min(plugin_times), steps / min(raw_times)
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores; pybullet {pybullet.getAPIVersion()}, {processes} processes")
    print(f"batch {batch_size} x {int(ends[-1])} physics steps of {config.timestep_s * 1e3:.2f} ms ({args.frames} frames "
          f"at {FPS:g} fps), {len(batch.object_names)} objects, {int(batch.unstable.sum())} unstable")
    print(f"plugin path (spline -> IK -> rollout -> forces, poses): best {min(plugin_times):.3f} s of {args.repeats} "
          f"-> {plugin_rate:,.0f} steps/s")
    print(f"raw PyBullet stepping, precomputed targets: best {min(raw_times):.3f} s -> {raw_rate:,.0f} steps/s")
    return {"pybullet_plugin_steps_per_s": round(plugin_rate, 1), "pybullet_raw_steps_per_s": round(raw_rate, 1),
            "pybullet_ratio": round(plugin_rate / raw_rate, 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64, help="candidates per batch (mujoco)")
    parser.add_argument("--pybullet-batch", type=int, default=16, help="candidates per batch (pybullet)")
    parser.add_argument("--frames", type=int, default=121, help="frames of the video clock at 24 fps")
    parser.add_argument("--threads", type=int, default=None, help="rollout threads / processes (default: all cores)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each path; the fastest counts")
    parser.add_argument("--engine", choices=("both", "mujoco", "pybullet"), default="both")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    threads = args.threads or os.cpu_count() or 1
    result: dict[str, float] = {}
    if args.engine in ("both", "mujoco"):
        result.update(mujoco_part(args, threads))
    if args.engine in ("both", "pybullet"):
        result.update(pybullet_part(args, threads))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
