"""A video's script: the nominal strategy, then the error model, then the hand.

:func:`make_script` is pure numpy (no rendering), so the error model can be checked over
hundreds of seeds quickly. Randomness: one ``numpy.random.SeedSequence`` from ``(seed, CRC-32
of the task name)`` is split into one named stream per concern (:data:`STREAMS`), so a knob's
setting never changes the draws of another concern, and each Bernoulli event (wrong goal,
interpenetration, floating, teleport) is exactly one uniform draw of its own stream.

Error model, in order (knobs in :data:`caster_scripted_video.specs.KNOBS`):

1. ``wrong_goal`` / ``interpenetration`` / ``float`` change the last move's goal: a wrong
   resting place on the table (a wrong pour spot, a hinge left part-way, a stroke off the
   surface); the goal sunk ``interpenetration_depth_m`` into its support (a hinge turned past
   its stop); released ``float_height_m`` above its goal (a hinge left short).
2. ``path_noise_m`` / ``orientation_noise_rad``: smooth noise (four random sinusoids of 0.3 to
   1.5 Hz, scaled to the standard deviation) on every moved object, times its carry envelope
   (zero at rest, so the first frame still shows the observation).
3. ``teleport``: the last moved object jumps ``teleport_distance_m`` sideways for 3 to 10
   frames while carried, then jumps back (the hand does not follow).
4. ``still_motion``: each object that should stay still slides ``still_motion_m`` (and turns
   up to 0.3 rad) over a random fifth of the video, with probability ``still_motion_rate``.
5. ``timing_jitter_s``: the whole video (objects and hand) is resampled on a smooth, monotone
   warp of its clock whose offset has this standard deviation (0 at the first frame).
6. ``vanish`` / ``morph`` (appearance, for measuring trackers): the last moved object is not
   drawn, or is drawn in other colours, for ``vanish_duration_s`` / ``morph_duration_s`` from
   a random frame once it moves. Its poses are unchanged: what it does, not how it looks.

The error flags name what shows in which frames: ``wrong_goal``, ``interpenetration``,
``float``, ``teleport``, ``still_motion:<object>``, ``path_noise``, ``orientation_noise``,
``timing_jitter``, ``hand`` (the occluder is drawn), ``vanish`` and ``morph`` (the frames where
the last moved object is not drawn, or drawn changed: ``events`` names it).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.cavities import container_cavity
from caster_core.geometry import (
    matrix_to_quat,
    normalize_quat,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    rotvec_from_quat,
    transform_points,
)
from caster_core.specs import TaskSpec
from caster_scripted_video.strategies import Goal, Move, Planner, goals_from_task, minimum_jerk

F = NDArray[np.float64]
B = NDArray[np.bool_]
Z = np.array([0.0, 0.0, 1.0])

STREAMS = ("strategy", "wrong_goal", "interpenetration", "float", "teleport", "path", "orientation",
           "still", "timing", "hand", "depth", "vanish", "morph")
"""The named random streams, in the order they are spawned (new ones go last: the earlier
streams stay the same)."""

HAND_TRAVEL_U = 0.1
"""Normalized time the hand takes to come in before a grasp and to leave after a release."""

SKIN_RGB = ((224, 172, 138), (198, 134, 103), (141, 85, 54), (241, 194, 160), (170, 110, 80))


def streams(seed: int, task_name: str) -> dict[str, np.random.Generator]:
    """One ``Generator`` per name of :data:`STREAMS` for this seed and task."""
    sequence = np.random.SeedSequence([int(seed), zlib.crc32(task_name.encode())])
    return {name: np.random.default_rng(child) for name, child in zip(STREAMS, sequence.spawn(len(STREAMS)))}


@dataclass
class Script:
    """Everything a video shows, before rendering.

    ``names`` the movable objects (the simulator's ``object_names``); ``poses``/``nominal``
    ``(T, M, 7)`` in ``W`` with and without the error model; ``palm`` ``(T, 3)``, ``hand_poses``
    ``(T, 7)`` and ``hand_visible`` ``(T,)`` the occluder; ``finger_dir`` ``(T, 3)`` unit vectors
    from the palm towards the held object; ``arm_dir`` ``(3,)`` unit vector from the palm up the
    forearm; ``skin`` RGB; ``flags`` label -> ``(T,)``; ``wrong_goal``; ``events`` what was sampled."""

    names: tuple[str, ...]
    poses: F
    nominal: F
    palm: F
    hand_poses: F
    hand_visible: B
    finger_dir: F
    arm_dir: F
    skin: tuple[int, int, int]
    flags: dict[str, B]
    wrong_goal: bool
    strategy: str
    events: dict[str, Any] = field(default_factory=dict)


def smooth_noise(rng: np.random.Generator, times_s: F, dims: int, std: float) -> F:
    """``(T, dims)`` smooth noise of standard deviation ``std``: four sinusoids of random
    frequency (0.3 to 1.5 Hz), phase and weight per dimension."""
    frequency = rng.uniform(0.3, 1.5, (4, dims))
    phase = rng.uniform(0.0, 2.0 * np.pi, (4, dims))
    weight = rng.normal(0.0, 1.0, (4, dims))
    weight /= np.sqrt((weight**2).sum(axis=0, keepdims=True) / 2.0) + 1e-12  # each sum of sines has variance 1
    return std * np.einsum("kd,tkd->td", weight, np.sin(2.0 * np.pi * frequency[None] * times_s[:, None, None] + phase[None]))


def slerp_frames(poses: F, position: F) -> F:
    """Poses ``(T, 7)`` sampled at fractional frame indices ``position`` ``(T,)`` (linear in
    position, geodesic in rotation, between the neighbouring frames)."""
    T = poses.shape[0]
    position = np.clip(position, 0.0, T - 1)
    i0 = np.floor(position).astype(int)
    i1 = np.minimum(i0 + 1, T - 1)
    w = (position - i0)[:, None]
    out = np.empty_like(poses)
    out[:, :3] = poses[i0, :3] * (1.0 - w) + poses[i1, :3] * w
    q0 = poses[i0, 3:]
    delta = rotvec_from_quat(quat_multiply(quat_conjugate(q0), poses[i1, 3:]))
    out[:, 3:] = normalize_quat(quat_multiply(q0, quat_from_rotvec(delta * w)))
    return out


def _hinge_lever(planner: Planner, name: str) -> float:
    obj = planner.scene.object(name)
    assert obj.attached is not None
    X_WP = planner.geometry.pose[obj.attached.parent]
    anchor = transform_points(X_WP, np.asarray(obj.attached.anchor)[None])[0]
    return max(float(np.linalg.norm(planner.geometry.centre(name) - anchor)), 0.02)


def _plan(task: TaskSpec, T: int, rng: dict[str, np.random.Generator], wrong: bool, sink_m: float,
          float_m: float) -> tuple[Planner, list[Move], dict[str, F], list[tuple[str, Goal]]]:
    """The strategy's moves with the goal-changing errors of the last move applied."""
    planner = Planner(task, T)
    g = planner.geometry
    rs = rng["strategy"]
    goals = goals_from_task(task, g)
    u0, u1 = rs.uniform(0.12, 0.25), rs.uniform(0.75, 0.88)
    n = max(len(goals), 1)
    gap = 0.2 if n > 1 else 0.0
    length = (u1 - u0 - gap * (n - 1)) / n
    poses = {name: np.repeat(g.pose[name][None], T, axis=0) for name in task.scene.object_names()}
    moves: list[Move] = []
    for i, (name, goal) in enumerate(goals):
        a = u0 + i * (length + gap)
        b = a + length
        last = i == len(goals) - 1
        w, sink, lift = wrong and last, sink_m if last else 0.0, float_m if last else 0.0
        if goal.kind in ("inside", "on_top", "near", "shift"):
            position, yaw = planner.goal_pose(name, goal, rs)
            if w:
                position = planner.wrong_position(name, position[:2], rng["wrong_goal"])
            move = planner.place(name, position, a, b, rs, yaw, sink_m=sink, float_m=lift)
        elif goal.kind == "hinge":
            hinge = task.scene.object(name).attached
            assert hinge is not None
            lo, hi = hinge.range_rad
            a0 = hinge.initial_rad
            # A part left part-way falls to a stop: turned down to its lowest angle, or up to its highest.
            if "max_rad" in goal.params:
                rs.uniform(lo, max(lo, min(hi, 0.5 * goal.params["max_rad"])))  # drawn as before, so the later draws stay
                angle = lo
            elif "min_rad" in goal.params:
                angle = hi
            else:
                angle = lo if abs(a0 - lo) > abs(hi - a0) else hi
            direction = np.sign(angle - a0) or 1.0
            lever = _hinge_lever(planner, name)
            if w:
                angle = a0 + rng["wrong_goal"].uniform(0.1, 0.4) * (angle - a0)
            angle += direction * (sink - lift) / lever
            move = planner.hinge(name, angle, a, b, rs)
        elif goal.kind == "pour":
            container = goal.params["container"]
            group = next(gr for gr in task.scene.particles if goal.params["particles"][0] in gr.names())
            cavity = container_cavity(task.scene.object(container))
            floor_W = transform_points(g.pose[container], np.array([[0.0, 0.0, cavity.floor_z]]))[0]
            centre, top = floor_W[:2], g.top(container)
            # Spheres land on the cavity's floor, within half of what its section leaves them.
            section = cavity.half_width_at(cavity.floor_z)
            room = 0.5 * max(section - group.radius, 0.0)
            surface = floor_W[2] + group.radius
            if w:
                centre = planner.wrong_position(name, centre, rng["wrong_goal"])[:2]
                top, surface, room = task.scene.table.height, task.scene.table.height + group.radius, 0.06

            def landing(r: np.random.Generator, c: F = centre, s: float = surface, rr: float = room) -> F:
                angle, radius = r.uniform(0.0, 2.0 * np.pi), rr * np.sqrt(r.uniform())
                return np.array([c[0] + radius * np.cos(angle), c[1] + radius * np.sin(angle), s])

            move = planner.pour(name, centre, top, goal.params["particles"], a, b, rs, landing)
        elif goal.kind == "stroke":
            path = goal.params["path"].copy()
            if w:
                angle = rng["wrong_goal"].uniform(0.0, 2.0 * np.pi)
                path[:, :2] += rng["wrong_goal"].uniform(0.15, 0.25) * np.array([np.cos(angle), np.sin(angle)])
            path[:, 2] += lift - sink
            move = planner.stroke(name, path, a, b, rs)
        else:
            raise ValueError(f"unknown goal kind {goal.kind!r}")
        moves.append(move)
        poses[name] = move.poses
        poses.update(move.riders)
        planner.placed[name] = move.poses[-1]
    planner.children_follow(poses, {m.name for m in moves} | {r for m in moves for r in m.riders})
    return planner, moves, poses, goals


def make_script(task: TaskSpec, seed: int, num_frames: int, fps: float, knobs: dict[str, float],
                view_position: F) -> Script:
    """The script of video ``seed`` (see the module docstring). ``view_position`` ``(3,)`` is
    the camera centre in ``W`` (the forearm comes in from one side of the view)."""
    T = int(num_frames)
    rng = streams(seed, task.name)
    wrong = bool(rng["wrong_goal"].random() < knobs["wrong_goal_rate"])
    sink = bool(rng["interpenetration"].random() < knobs["interpenetration_rate"])
    floats = bool(rng["float"].random() < knobs["float_rate"])
    teleport = bool(rng["teleport"].random() < knobs["teleport_rate"])
    sink_m = knobs["interpenetration_depth_m"] if sink else 0.0
    float_m = knobs["float_height_m"] if floats else 0.0

    nominal_rng = streams(seed, task.name)
    planner, _, nominal_poses, _ = _plan(task, T, nominal_rng, False, 0.0, 0.0)
    planner, moves, poses, goals = _plan(task, T, rng, wrong, sink_m, float_m)
    u = planner.u
    times = np.arange(T) / float(fps)
    flags: dict[str, B] = {}
    events: dict[str, Any] = {"goals": [{"object": n, "kind": g.kind} for n, g in goals]}
    last = moves[-1] if moves else None
    after = (u >= last.arrive) if last is not None else np.zeros(T, bool)
    flags["wrong_goal"] = after & wrong & (last is not None)
    flags["interpenetration"] = after & (sink_m > 0) & (last is not None) & (last.kind != "pour")
    flags["float"] = after & (float_m > 0) & (last is not None) & (last.kind != "pour")
    events.update(wrong_goal=bool(wrong and last is not None),
                  interpenetration_m=sink_m if flags["interpenetration"].any() else 0.0,
                  float_m=float_m if flags["float"].any() else 0.0)

    # 2. smooth path and orientation noise on every moved object, times its carry envelope
    riders = {m.name: list(m.riders) for m in moves}
    for knob, label, key in (("path_noise_m", "path_noise", "path"), ("orientation_noise_rad", "orientation_noise", "orientation")):
        flags[label] = np.zeros(T, bool)
        if knobs[knob] <= 0:
            continue
        for move in moves:
            noise = smooth_noise(rng[key], times, 3, knobs[knob]) * move.carry[:, None]
            for name in [move.name, *riders[move.name]]:
                poses[name] = poses[name].copy()
                if key == "path":
                    poses[name][:, :3] += noise
                else:
                    poses[name][:, 3:] = normalize_quat(quat_multiply(quat_from_rotvec(noise), poses[name][:, 3:]))
            flags[label] |= move.carry > 0

    # the hand follows the held object as it is before glitches
    hand = _hand(planner, moves, poses, rng["hand"], view_position)

    # 3. teleport
    flags["teleport"] = np.zeros(T, bool)
    if teleport and last is not None:
        carried = np.flatnonzero(last.carry > 0.5)
        if carried.size:
            r = rng["teleport"]
            start = int(r.choice(carried))
            span = int(r.integers(3, 11))
            angle = r.uniform(0.0, 2.0 * np.pi)
            jump = knobs["teleport_distance_m"] * np.array([np.cos(angle), np.sin(angle), 0.0])
            frames = np.arange(start, min(T, start + span))
            poses[last.name] = poses[last.name].copy()
            poses[last.name][frames, :3] += jump
            flags["teleport"][frames] = True
            events["teleport"] = {"frame": start, "frames": int(frames.size), "jump_m": jump.tolist()}

    # 4. objects that should stay still
    moved = {m.name for m in moves} | {r for m in moves for r in m.riders}
    followers = {o.name for o in task.scene.objects if o.attached is not None and o.attached.parent in moved}
    still = [o.name for o in task.scene.objects if not o.fixed and o.name not in moved | followers]
    events["still_motion"] = []
    for name in still:
        r = rng["still"]
        happens = r.random() < knobs["still_motion_rate"]
        begin, angle, yaw = r.uniform(0.1, 0.7), r.uniform(0.0, 2.0 * np.pi), r.uniform(-0.3, 0.3)
        flag = np.zeros(T, bool)
        if happens and knobs["still_motion_m"] > 0:
            s = minimum_jerk((u - begin) / 0.2)
            shift = knobs["still_motion_m"] * np.array([np.cos(angle), np.sin(angle), 0.0])
            poses[name] = poses[name].copy()
            poses[name][:, :3] += s[:, None] * shift
            poses[name][:, 3:] = quat_multiply(quat_from_rotvec(np.outer(s, Z * yaw)), poses[name][:, 3:])
            flag = s > 1e-3
            events["still_motion"].append(name)
        flags[f"still_motion:{name}"] = flag

    # 5. timing jitter: resample everything on a warped clock
    flags["timing_jitter"] = np.zeros(T, bool)
    if knobs["timing_jitter_s"] > 0 and T > 1:
        offset = smooth_noise(rng["timing"], times, 1, knobs["timing_jitter_s"])[:, 0] * (1.0 - np.exp(-times / 0.2))
        warped = np.maximum.accumulate(np.clip(times + offset, 0.0, times[-1]))
        position = warped * float(fps)
        for name in poses:
            poses[name] = slerp_frames(poses[name], position)
        frames_at = np.arange(T)
        hand["hand_poses"] = slerp_frames(hand["hand_poses"], position)
        for key in ("palm", "finger_dir"):
            hand[key] = np.stack([np.interp(position, frames_at, hand[key][:, k]) for k in range(3)], axis=1)
        hand["visible"] = np.interp(position, frames_at, hand["visible"].astype(float)) > 0.5
        flags["timing_jitter"] = np.abs(warped - times) > 0.5 / float(fps)
        events["timing_offset_s_max"] = float(np.abs(warped - times).max())
    flags["hand"] = hand["visible"].copy()

    # 6. appearance: the last moved object vanishes or morphs for a while
    for label in ("vanish", "morph"):
        flags[label] = np.zeros(T, bool)
        happens = bool(rng[label].random() < knobs[f"{label}_rate"])
        moving = np.flatnonzero(last.carry > 0) if last is not None else np.zeros(0, int)
        if happens and moving.size and knobs[f"{label}_duration_s"] > 0:
            start = int(rng[label].integers(int(moving[0]), int(moving[-1]) + 1))
            frames = np.arange(start, min(T, start + max(1, round(knobs[f"{label}_duration_s"] * float(fps)))))
            flags[label][frames] = True
            events[label] = {"object": last.name, "frame": start, "frames": int(frames.size)}

    names = tuple(o.name for o in task.scene.objects if not o.fixed)
    finger = hand["finger_dir"] / (np.linalg.norm(hand["finger_dir"], axis=1, keepdims=True) + 1e-12)
    return Script(
        names=names,
        poses=np.stack([poses[n] for n in names], axis=1) if names else np.zeros((T, 0, 7)),
        nominal=np.stack([nominal_poses[n] for n in names], axis=1) if names else np.zeros((T, 0, 7)),
        palm=hand["palm"], hand_poses=hand["hand_poses"], hand_visible=hand["visible"], finger_dir=finger,
        arm_dir=hand["arm_dir"], skin=hand["skin"], flags=flags, wrong_goal=bool(wrong and last is not None),
        strategy="+".join(f"{m.kind}:{m.name}" for m in moves) or "still", events=events,
    )


def _hand(planner: Planner, moves: list[Move], poses: dict[str, F], rng: np.random.Generator,
          view_position: F) -> dict[str, Any]:
    """Palm positions, poses and visibility of the hand that does the moves."""
    T, u = planner.T, planner.u
    skin = SKIN_RGB[int(rng.integers(len(SKIN_RGB)))]
    skin = tuple(int(np.clip(c + rng.integers(-12, 13), 0, 255)) for c in skin)
    centre = np.asarray(planner.scene.table.center, float)
    view = np.asarray(view_position, float)[:2] - centre
    view = view / (np.linalg.norm(view) + 1e-9)
    turn = rng.choice([-1.0, 1.0]) * rng.uniform(0.6, 1.2)
    c, s = np.cos(turn), np.sin(turn)
    elevation = rng.uniform(0.5, 0.9)
    horizontal = np.array([c * view[0] - s * view[1], s * view[0] + c * view[1]])
    arm = np.array([*(np.cos(elevation) * horizontal), np.sin(elevation)])
    palm = np.zeros((T, 3))
    finger = np.tile(-arm, (T, 1))
    visible = np.zeros(T, bool)
    if moves:
        palm[:] = poses[moves[0].name][0, :3] + arm * 0.6
    for move in moves:
        held = poses[move.name]
        grasp = transform_points(held, np.repeat(move.grasp_O[None], T, axis=0)[:, None])[:, 0]
        centre_W = held[:, :3]
        enter = grasp[np.searchsorted(u, move.start).clip(0, T - 1)] + arm * 0.6
        leave = grasp[np.searchsorted(u, move.end).clip(0, T - 1)] + arm * 0.6
        holding = (u >= move.start) & (u <= move.end)
        coming = (u >= move.start - HAND_TRAVEL_U) & (u < move.start)
        going = (u > move.end) & (u <= move.end + HAND_TRAVEL_U)
        i_start = int(np.searchsorted(u, move.start).clip(0, T - 1))
        i_end = int(min(np.searchsorted(u, move.end, side="right") - 1, T - 1))
        s_in = minimum_jerk((u - (move.start - HAND_TRAVEL_U)) / HAND_TRAVEL_U)[:, None]
        s_out = minimum_jerk((u - move.end) / HAND_TRAVEL_U)[:, None]
        palm[holding] = grasp[holding]
        palm[coming] = (enter + (grasp[i_start] - enter) * s_in)[coming]
        palm[going] = (grasp[i_end] + (leave - grasp[i_end]) * s_out)[going]
        finger[holding | coming | going] = (centre_W - palm)[holding | coming | going]
        finger[coming] = (centre_W[i_start] - palm)[coming]
        finger[going] = (centre_W[i_end] - palm)[going]
        visible |= holding | coming | going
    z = -arm
    x = np.cross(Z, z)
    x = x / (np.linalg.norm(x) + 1e-12) if np.linalg.norm(x) > 1e-6 else np.array([1.0, 0.0, 0.0])
    R = np.stack([x, np.cross(z, x), z], axis=1)
    hand_poses = np.concatenate([palm, np.repeat(matrix_to_quat(R)[None], T, axis=0)], axis=1)
    return {"palm": palm, "hand_poses": hand_poses, "visible": visible, "finger_dir": finger,
            "arm_dir": arm, "skin": skin}


__all__ = ["Script", "STREAMS", "make_script", "streams", "smooth_noise", "slerp_frames"]
