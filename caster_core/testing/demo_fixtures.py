"""Tiny demonstrations built in code, without physics, for the TemporalSegmenter checks and tests.

:func:`tiny_demonstration` scripts a teleoperation of the tiny task
(:func:`caster_core.testing.fixtures.tiny_task`: a 5 cm block, a bowl, a mug) as a smooth TCP
path through key poses, with the signals a recording would log and the truth a twin would keep:

- ``pick_place``: from above the table down to the block, the gripper closes from 0.08 m onto
  the block's 0.05 m over 0.25 s, lifts, carries the block over the bowl (turning it 30 deg
  about z on the way), lowers it onto the bowl, opens to 0.08 m and retreats;
- ``two_picks``: the same, then the mug is picked by its handle (the fingers close to 0.03 m at
  the mug's wall, near its rim) and set on a fixed ``coaster`` added to the scene;
- ``no_grasp``: the TCP goes down to the block and back up; the gripper never closes;
- ``missed_grasp``: the TCP goes down beside the block and the gripper closes on nothing
  (to 0 m), opens again and withdraws.

Signals: ``gripper_width`` follows a smoothstep from the command (plus 0.1 mm noise);
``gripper_targets`` step at the command; ``ee_poses`` the TCP pointing down; the joint
positions are a smooth stand-in for the arm's configuration (a fixed map of the TCP position,
not the Panda's inverse kinematics) and the joint targets lead them by one frame; the torques a
gravity-like function of the joint positions, plus an acceleration term, plus the held
object's weight from the lift to the release, plus a squeeze transient on the wrist joints while the
fingers close on an object (decaying in 40 ms), plus 0.02 N m noise. Camera frames of the
scene's ``front`` camera every ``stride``-th frame are drawn by
:func:`caster_core.testing.synthetic.render_scene` with each object at its true position, so
the held object is seen moving.

Truth (:class:`~caster_core.demos.DemoTruth`): the boundary between a ``pick`` and the
``place`` that follows it is the frame the grasp settled (the closing ramp's end); a
``place`` ends the frame the release settled (the opening ramp's end) and the next ``pick``
starts there; the frames after the last release belong to the last ``place`` (the retreat).
``pick`` entities are ``(object,)``; ``place`` entities ``(object, target)``, the target the
anchor. Missed and absent grasps give no segments.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import CameraStream, Demonstration, DemoTruth, SkillSegment
from caster_core.geometry import compose_poses, invert_pose, quat_from_rotvec, quat_multiply
from caster_core.specs import TaskSpec
from caster_core.testing.fixtures import TINY_DESCRIPTIONS, tiny_task
from caster_core.testing.synthetic import camera_of, render_scene

__all__ = ["DEMO_VARIANTS", "OPEN_WIDTH_M", "tiny_demonstration", "tiny_demo_task"]

F = NDArray[np.float64]
Variant = Literal["pick_place", "two_picks", "no_grasp", "missed_grasp"]

DEMO_VARIANTS: tuple[str, ...] = ("pick_place", "two_picks", "no_grasp", "missed_grasp")
"""The scripts :func:`tiny_demonstration` can play."""

OPEN_WIDTH_M = 0.08
"""The open gripper's width (m)."""

CLOSING_S = 0.25
"""How long the fingers take to close onto an object, or to open from it (s)."""

_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # TCP z pointing down: a half turn about x
_Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
_P_HOME = np.array([0.31, 0.0, 0.48])
_LOAD_LEVER_M = np.array([0.0, 0.55, 0.0, -0.35, 0.0, 0.12, 0.0])  # how a held weight loads each joint
_SQUEEZE_NM = np.array([0.0, 0.0, 0.0, 0.0, 0.6, 0.9, 0.4])  # finger-closing reaction on the wrist


def tiny_demo_task(variant: str = "pick_place", fps: float = 24.0, num_frames: int = 121) -> TaskSpec:
    """The tiny task on a ``num_frames`` clock at ``fps``; ``two_picks`` adds a fixed 14 x 14 x
    1 cm ``coaster`` (described as "a flat grey coaster") at (0.40, -0.28) for the mug."""
    data = tiny_task().model_dump(mode="json")
    data["clock"] = {"num_frames": int(max(num_frames, 2)), "fps": float(fps)}
    if variant == "two_picks":
        data["scene"]["objects"].append({
            "name": "coaster", "shape": {"type": "box", "size": [0.14, 0.14, 0.01]},
            "pose": [0.40, -0.28, 0.005, 1.0, 0.0, 0.0, 0.0], "fixed": True, "rgba": [0.55, 0.55, 0.55, 1.0],
        })
        data["descriptions"] = {**TINY_DESCRIPTIONS, "coaster": "a flat grey coaster"}
        data["prompt"] = "a person puts the red block into the blue bowl, then the yellow mug on the grey coaster"
    return TaskSpec.model_validate(data)


@dataclass
class _Script:
    """Key poses and gripper events of a script on the clock (seconds)."""

    times: list[float]
    positions: list[F]
    yaws: list[float]
    closes: list[tuple[float, float, str | None]]  # (command time, width closed onto, object or None)
    opens: list[float]  # command times


def _key(script: _Script, duration_s: float, position: tuple[float, float, float], yaw: float | None = None) -> None:
    script.times.append(script.times[-1] + duration_s)
    script.positions.append(np.asarray(position, float))
    script.yaws.append(script.yaws[-1] if yaw is None else yaw)


def _script(variant: str, scale: F) -> _Script:
    """The variant's key poses; ``scale`` stretches each phase (seeded timing jitter)."""
    s = iter(scale)
    script = _Script([0.0], [np.array([0.35, -0.05, 0.30])], [0.0], [], [])

    def key(duration_s: float, position: tuple[float, float, float], yaw: float | None = None) -> None:
        _key(script, duration_s * next(s), position, yaw)

    def wait(duration_s: float) -> None:
        key(duration_s, tuple(script.positions[-1]))

    def close(width: float, held: str | None) -> None:
        script.closes.append((script.times[-1], width, held))
        _key(script, CLOSING_S + 0.25 * next(s), tuple(script.positions[-1]))  # the closing itself is not stretched

    def open_() -> None:
        script.opens.append(script.times[-1])
        _key(script, CLOSING_S + 0.25 * next(s), tuple(script.positions[-1]))

    wait(0.5)
    if variant == "missed_grasp":
        key(1.2, (0.45, -0.20, 0.12))
        key(0.6, (0.45, -0.20, 0.03))
        wait(0.1)
        close(0.0, None)
        wait(0.3)
        open_()
        key(0.8, (0.45, -0.20, 0.25))
        wait(0.3)
        return script
    key(1.2, (0.45, -0.10, 0.12))
    key(0.6, (0.45, -0.10, 0.025))
    wait(0.1)
    if variant == "no_grasp":
        wait(0.6)
        key(0.8, (0.45, -0.10, 0.25))
        wait(0.3)
        return script
    close(0.05, "block")
    key(0.7, (0.45, -0.10, 0.20))
    key(1.2, (0.50, 0.15, 0.20), yaw=np.deg2rad(30.0))
    key(0.6, (0.50, 0.15, 0.067))
    wait(0.1)
    open_()
    key(0.8, (0.50, 0.15, 0.25))
    if variant == "two_picks":
        key(1.0, (0.65, -0.04, 0.16), yaw=0.0)
        key(0.6, (0.65, -0.04, 0.08))
        wait(0.1)
        close(0.03, "mug")
        key(0.6, (0.65, -0.04, 0.20))
        key(1.2, (0.40, -0.32, 0.20))
        key(0.6, (0.40, -0.32, 0.092))
        wait(0.1)
        open_()
        key(0.8, (0.40, -0.32, 0.25))
    wait(0.3)
    return script


def _smoothstep(x: F) -> F:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _interpolate(times: F, keys: list[float], values: F) -> F:
    """Values ``(T, k)`` through key values ``(K, k)`` at key times, smoothstep between keys."""
    out = np.empty((times.size, values.shape[1]))
    index = np.clip(np.searchsorted(keys, times, side="right") - 1, 0, len(keys) - 2)
    t0, t1 = np.asarray(keys)[index], np.asarray(keys)[index + 1]
    u = _smoothstep((times - t0) / np.maximum(t1 - t0, 1e-9))
    out[:] = values[index] + u[:, None] * (values[index + 1] - values[index])
    return out


def _joint_positions(positions: F, yaws: F) -> F:
    """A smooth stand-in configuration ``(T, 7)`` for TCP positions and yaws."""
    x, y, z = positions.T
    reach = np.hypot(x, y) - np.hypot(*_P_HOME[:2])
    height = z - _P_HOME[2]
    q = np.repeat(_Q_HOME[None], positions.shape[0], axis=0)
    q[:, 0] = np.arctan2(y, x)
    q[:, 1] += 1.4 * reach - 0.9 * height
    q[:, 3] += 2.1 * reach + 0.6 * height
    q[:, 5] += 0.7 * reach - 1.5 * height
    q[:, 6] += yaws - q[:, 0]
    return q


def _gravity_torques(q: F) -> F:
    """A gravity-like torque ``(T, 7)`` (N m) for configurations ``q``."""
    tau = np.zeros_like(q)
    tau[:, 1] = -22.0 * np.sin(q[:, 1]) - 9.0 * np.sin(q[:, 1] + q[:, 3])
    tau[:, 3] = 9.0 * np.sin(q[:, 1] + q[:, 3]) + 1.2
    tau[:, 5] = 1.5 * np.cos(q[:, 1] + q[:, 3] + q[:, 5])
    tau[:, 0] = 0.1 * np.sin(q[:, 0])
    tau[:, 2] = 0.3 * np.sin(q[:, 1]) * np.cos(q[:, 2])
    tau[:, 4] = 0.2 * np.cos(q[:, 4])
    tau[:, 6] = 0.05
    return tau


@functools.lru_cache(maxsize=32)
def tiny_demonstration(variant: str = "pick_place", fps: float = 24.0, stride: int = 4, seed: int = 0,
                       ) -> tuple[Demonstration, DemoTruth]:
    """A scripted teleoperation of the tiny task (module docstring) and its truth.

    ``variant`` one of :data:`DEMO_VARIANTS`; ``fps`` the demo clock; ``stride`` records a
    camera frame every ``stride``-th clock frame; ``seed`` sets the noise, the table texture
    and the timing (each phase of the script stretched by 0.9-1.1; the gripper's closing time
    stays :data:`CLOSING_S`). The same arguments give the same (shared, read-only) objects.
    """
    if variant not in DEMO_VARIANTS:
        raise ValueError(f"unknown demo variant {variant!r}; choose one of {DEMO_VARIANTS}")
    if fps <= 0 or stride < 1:
        raise ValueError(f"fps must be positive and stride at least 1, got fps={fps}, stride={stride}")
    rng = np.random.default_rng(seed)
    script = _script(variant, rng.uniform(0.9, 1.1, size=64))
    T = int(np.floor(script.times[-1] * fps)) + 1
    task = tiny_demo_task(variant, fps, T)
    times = np.arange(T) / fps

    positions = _interpolate(times, script.times, np.array(script.positions))
    yaws = _interpolate(times, script.times, np.array(script.yaws)[:, None])[:, 0]
    quats = quat_multiply(quat_from_rotvec(np.stack([np.zeros(T), np.zeros(T), yaws], axis=1)), _DOWN)
    ee_poses = np.concatenate([positions, quats], axis=1)

    # Gripper: width, command, and the frames each grasp and release settled.
    width = np.full(T, OPEN_WIDTH_M)
    command = np.zeros(T)
    events = sorted([(t, "close", w, held) for t, w, held in script.closes] + [(t, "open", 0.0, None) for t in script.opens],
                    key=lambda e: e[0])
    current, holding = OPEN_WIDTH_M, None
    grasps: list[tuple[int, str]] = []  # (settled frame, object)
    releases: list[int] = []
    holds: list[tuple[int, int, str]] = []  # (settled frame, release command frame, object)
    squeeze = np.zeros(T)
    for t_command, what, closed_width, held in events:
        ramp = _smoothstep((times - t_command) / CLOSING_S)
        after = times >= t_command
        target = closed_width if what == "close" else OPEN_WIDTH_M
        width[after] = (current + ramp * (target - current))[after]
        command[after] = 1.0 if what == "close" else 0.0
        settled = int(np.ceil((t_command + CLOSING_S) * fps - 1e-9))
        if what == "close" and held is not None:
            grasps.append((settled, held))
            holding = held
            decay = np.exp(-np.clip(times - (t_command + CLOSING_S), 0.0, None) / 0.04)
            squeeze += np.where(after, ramp * decay, 0.0)
        elif what == "open":
            if holding is not None:
                releases.append(settled)
                holds.append((grasps[-1][0], int(np.ceil(t_command * fps - 1e-9)), holding))
            holding = None
        current = target
    width = np.clip(width + rng.normal(0.0, 1e-4, T), 0.0, None)

    # Objects: a held object follows the TCP from its grasp until its release command, then
    # rests where it was let go (on its support).
    scene = task.scene
    movable = [o for o in scene.objects if not o.fixed]
    object_names = tuple(o.name for o in movable)
    object_poses = np.repeat(np.array([o.pose for o in movable], float)[None], T, axis=0)
    rest_z = {"block": 0.04 + 0.025, "mug": 0.01 + 0.05}
    for grasp_frame, release_frame, name in holds:
        m = object_names.index(name)
        X_TO = compose_poses(invert_pose(ee_poses[grasp_frame]), object_poses[grasp_frame, m])
        held_poses = compose_poses(ee_poses[grasp_frame:release_frame], np.broadcast_to(X_TO, (release_frame - grasp_frame, 7)))
        object_poses[grasp_frame:release_frame, m] = held_poses
        rest = held_poses[-1].copy()
        rest[2] = rest_z[name]
        object_poses[release_frame:, m] = rest

    # Arm: configuration, gravity-like torque, acceleration, load and squeeze.
    q = _joint_positions(positions, yaws)
    accel = np.gradient(np.gradient(positions, axis=0), axis=0) * fps * fps
    tau = _gravity_torques(q)
    tau[:, 1] += 1.5 * accel[:, 2] + 0.8 * np.hypot(accel[:, 0], accel[:, 1])
    tau[:, 3] += -0.8 * accel[:, 2]
    masses = {o.name: o.mass_kg for o in movable}
    for grasp_frame, release_frame, name in holds:
        # The weight moves from the support to the hand as the lift begins (over 0.1 s), and
        # back while the fingers open.
        opened = int(np.ceil(CLOSING_S * fps))
        rising = grasp_frame + int(np.argmax(positions[grasp_frame:release_frame, 2] > positions[grasp_frame, 2] + 0.002))
        load = np.zeros(T)
        load[rising:release_frame] = np.clip((times[rising:release_frame] - times[rising]) / 0.1, 0.0, 1.0)
        load[release_frame:release_frame + opened] = np.linspace(1.0, 0.0, len(load[release_frame:release_frame + opened]))
        tau += np.outer(load * masses[name] * 9.81, _LOAD_LEVER_M)
    tau += np.outer(squeeze, _SQUEEZE_NM)
    tau += rng.normal(0.0, 0.02, tau.shape)
    joint_targets = np.concatenate([q[1:], q[-1:]], axis=0)

    # Cameras: the scene camera every stride-th frame, each object at its true position.
    frames = np.arange(0, T, stride)
    fixed = {o.name: np.asarray(o.pose[:3], float) for o in scene.objects if o.fixed}
    rgb, depth, segmentation = [], [], []
    for frame in frames:
        centres = np.array([object_poses[frame, object_names.index(o.name), :3] if not o.fixed else fixed[o.name]
                            for o in scene.objects])
        picture = render_scene(scene, "front", centres, texture_seed=seed)
        rgb.append(picture.rgb)
        depth.append(picture.depth)
        segmentation.append(picture.segmentation)
    intrinsics, X_WC = camera_of(scene, "front")
    camera = CameraStream("front", frames, np.array(rgb), np.array(depth), intrinsics, X_WC)

    goals = {"pick_place": "put(block, bowl)", "two_picks": "put(block, bowl); put(mug, coaster)",
             "no_grasp": "reach(block)", "missed_grasp": "reach(block)"}
    demo = Demonstration(
        domain="tiny", seed=seed, goal=goals[variant], task=task, fps=fps, joint_positions=q, joint_torques=tau,
        gripper_width=width, ee_poses=ee_poses, joint_targets=joint_targets, gripper_targets=command, cameras=(camera,),
        provenance={"fixture": "caster_core.testing.demo_fixtures.tiny_demonstration", "variant": variant, "seed": seed},
    )

    targets = {"block": "bowl", "mug": "coaster"}
    segments: list[SkillSegment] = []
    start = 0
    for k, (grasp_frame, name) in enumerate(grasps):
        end = T if k == len(grasps) - 1 else releases[k]
        segments.append(SkillSegment("pick", start, grasp_frame, (name,), name))
        segments.append(SkillSegment("place", grasp_frame, end, (name, targets[name]), targets[name]))
        start = releases[k]
    truth = DemoTruth(object_names=object_names, object_poses=object_poses, segmentation={"front": np.array(segmentation)},
                      labels_order=scene.object_names(), segments=tuple(segments))
    return demo, truth
