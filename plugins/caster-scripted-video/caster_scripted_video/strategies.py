"""Nominal human strategies: where each object goes, along which path, with which timing.

A strategy is a list of :class:`Move` s, one per object the hand handles, each in its own slot
of the normalized video time ``u`` in [0, 1] (frame ``t`` of ``T`` is at ``u = t / (T - 1)``).
Goals come from the task's success predicate when it names one (``inside``, ``on_top``,
``near_pose``, ``stacked``, ``hinge_angle``, ``trace_matches``, ``poured_fraction``), otherwise
from its first relation or context object (put it on top), otherwise a short move on the table.
The motion kinds:

- ``place``: lift, carry along a quartic Bezier path (vertical lift-off and set-down, a random
  sideways bulge and apex height), set down at the goal, with a small random turn about z;
- ``hinge``: turn a hinged part about its hinge to the goal angle;
- ``pour``: carry the vessel beside the container, tilt its mouth over it, hold, tilt back and
  put it back near where it was; particles ride in the vessel and fall into the container;
- ``stroke``: carry a tool to the start of a path on a surface, trace it, lift it, put it back.

Every random choice (timing, path shape, apex height, speed profile, small goal offsets) is
drawn from the ``Generator`` passed in. Poses are ``(..., 7)`` ``[x, y, z, qw, qx, qy, qz]`` in
``W``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.cavities import container_cavity
from caster_core.containers import toaster_slots
from caster_core.geometry import (
    compose_poses,
    invert_pose,
    matrix_to_pose,
    pose_to_matrix,
    quat_from_rotvec,
    quat_multiply,
    quat_to_matrix,
    transform_points,
)
from caster_core.scene import hinge_transform, initial_poses
from caster_core.shapes import object_aabb, object_parts, penetration_depth, place_parts, signed_distance, table_part
from caster_core.specs import SceneSpec, TaskSpec

F = NDArray[np.float64]
Z = np.array([0.0, 0.0, 1.0])


STROKE_LIFT_M = 0.12
"""How high (m) a tool is held above a stroke's start before it goes down to draw, and lifted
after it, before it moves sideways: clear of the surface by more than a drawing's contact
distance plus what a video validator allows for tracking (1 cm + 6 cm)."""

POUR_DROP_M = 0.03
"""How far (m) a vessel is lowered while it tilts to pour (and raised while it tilts back):
it arrives upright that much above its pour pose, clear of the container's rim."""

INSIDE_CLEARANCE_M = 0.01
"""How far (m) an object put inside a container keeps from its walls and from other objects
(the evaluation world moves objects by up to 1.5 cm; a tip on the rim would leave it there)."""

INSIDE_ATTEMPTS = 64
"""Resting poses tried for an ``inside`` goal before the cavity's middle is taken."""

FLOOR_TOLERANCE_M = 0.002
"""A body lowered into a container stands on its floor when it comes to rest this close (m) to
the floor's height; higher, it leans on a wall (and slides once let go)."""

DROP_STEPS = 18
"""Bisection steps that lower a placed object onto what is under it (0.2 m to under 1 micron)."""


def minimum_jerk(s: F) -> F:
    """``10 s^3 - 15 s^4 + 6 s^5`` of ``s`` clipped to [0, 1]: zero speed and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def slot_progress(u: F, start: float, end: float, power: float = 1.0) -> F:
    """Progress in [0, 1] over the slot ``[start, end]`` of normalized time ``u``: minimum jerk
    of ``tau ** power`` (``power`` != 1 moves the speed peak earlier or later)."""
    tau = np.clip((u - start) / max(end - start, 1e-9), 0.0, 1.0)
    return minimum_jerk(tau**power)


def bezier(points: F, s: F) -> F:
    """Points ``(len(s), 3)`` on the Bezier curve with control points ``(n, 3)`` at ``s`` in [0, 1]."""
    n = points.shape[0] - 1
    s = s[:, None]
    return sum(comb(n, k) * s**k * (1.0 - s) ** (n - k) * points[k] for k in range(n + 1))


@dataclass
class Move:
    """One object handled by the hand in the slot ``[start, end]`` of normalized time.

    ``poses`` ``(T, 7)`` the object's nominal poses over the whole video; ``grasp_O`` ``(3,)``
    the grasp point in the object frame (where the palm is while holding); ``carry`` ``(T,)`` in
    [0, 1], how much the object is moving (0 at rest, 1 mid-carry), the envelope of path noise;
    ``arrive`` the normalized time the object reaches its goal (set-down); ``kind`` the motion
    kind; ``riders`` name -> ``(T, 7)`` poses of objects that ride along (particles, hinged
    children)."""

    name: str
    kind: str
    start: float
    end: float
    poses: F
    grasp_O: F
    carry: F
    arrive: float
    riders: dict[str, F] = field(default_factory=dict)
    goal: dict[str, Any] = field(default_factory=dict)


@dataclass
class Plan:
    """A strategy's nominal motion: every scene object's poses ``(T, 7)`` by name, the moves,
    and a label."""

    strategy: str
    poses: dict[str, F]
    moves: list[Move]


@dataclass
class Goal:
    """What a move should achieve: ``kind`` (inside, on_top, near, shift, hinge, stroke, pour)
    and its parameters (``container``/``support`` names, ``position`` (3,) m in W and
    ``tolerance_m``, ``min_rad``/``max_rad``, ``path`` (n, 3) tool positions in W, ``particles``)."""

    kind: str
    params: dict[str, Any]


class SceneGeometry:
    """Initial poses and bounding boxes of a scene's objects."""

    def __init__(self, scene: SceneSpec) -> None:
        self.scene = scene
        self.X = initial_poses(scene)
        self.pose = {name: matrix_to_pose(X) for name, X in self.X.items()}
        self.box = {o.name: object_aabb(o, self.X[o.name]) for o in scene.objects}

    def centre(self, name: str) -> F:
        lo, hi = self.box[name]
        return 0.5 * (lo + hi)

    def below(self, name: str) -> float:
        """Height (m) of the object's origin above its lowest point."""
        return float(self.pose[name][2] - self.box[name][0][2])

    def half_xy(self, name: str) -> F:
        lo, hi = self.box[name]
        return 0.5 * (hi[:2] - lo[:2])

    def top(self, name: str) -> float:
        return float(self.box[name][1][2])

    def highest(self, exclude: set[str]) -> float:
        tops = [self.top(o.name) for o in self.scene.objects if o.name not in exclude]
        return max(tops, default=self.scene.table.height)


def leaves(predicate: Any) -> list[tuple[str, dict[str, Any]]]:
    """The leaf predicates ``(type, fields)`` of a success predicate, ``all``/``any`` flattened
    and ``not`` skipped. Takes the typed form (``{type: all, of: [...]}`` or the models of
    :mod:`caster_core.predicates`) and the keyed form (``{all: [{inside: {...}}]}``)."""
    if predicate is None:
        return []
    if hasattr(predicate, "model_dump"):
        predicate = predicate.model_dump(mode="python")
    if not isinstance(predicate, Mapping):
        return []
    kind = predicate.get("type")
    if isinstance(kind, str):
        if kind in ("all", "any"):
            return [leaf for item in predicate.get("of", ()) for leaf in leaves(item)]
        if kind == "not":
            return []
        return [(kind, {k: v for k, v in predicate.items() if k != "type"})]
    out: list[tuple[str, dict[str, Any]]] = []
    for key, value in predicate.items():
        if key in ("all", "any") and isinstance(value, list | tuple):
            out += [leaf for item in value for leaf in leaves(item)]
        elif key != "not" and isinstance(value, Mapping):
            out.append((key, dict(value)))
    return out


def particle_names(task: TaskSpec) -> list[str]:
    """Objects of a ``poured_fraction`` predicate's particle group (``<group>_<i>``)."""
    found: list[str] = []
    for kind, value in leaves(task.success):
        if kind == "poured_fraction":
            prefix = value.get("group") or value.get("particles") or ""
            found += [n for n in task.scene.object_names() if n.startswith(f"{prefix}_")]
    return found


def goals_from_task(task: TaskSpec, geometry: SceneGeometry) -> list[tuple[str, Goal]]:
    """``(object, goal)`` per object the hand should handle, in order."""
    particles = set(particle_names(task))
    movers = [t for t in task.targets if t not in particles]
    found: dict[str, Goal] = {}
    order: list[str] = []

    def add(name: str | None, goal: Goal) -> None:
        if name in movers and name not in found:
            found[name] = goal
            order.append(name)

    for key, value in leaves(task.success):
        name = value.get("object")
        if key == "inside":
            add(name, Goal("inside", {"container": value["container"]}))
        elif key == "on_top":
            add(name, Goal("on_top", {"support": value["support"]}))
        elif key == "near_pose":
            position = np.asarray(value["position"], float)
            relative = value.get("relative_to")
            if relative:
                position = transform_points(geometry.pose[relative], position[None])[0]
            add(name, Goal("near", {"position": position, "tolerance_m": float(value.get("tolerance_m") or 0.02)}))
        elif key == "hinge_angle":
            add(name, Goal("hinge", {k: float(v) for k, v in value.items() if k in ("min_rad", "max_rad") and v is not None}))
        elif key == "trace_matches":
            if "stroke" in value:  # typed form: 2-D stroke on the surface's top, tip in the tool frame
                tool, surface = value["tool"], value["surface"]
                top_S = float(object_aabb(task.scene.object(surface), np.eye(4))[1][2])
                stroke = np.asarray(value["stroke"], float).reshape(-1, 2)
                points_S = np.column_stack([stroke, np.full(len(stroke), top_S)])
                tip_W = geometry.X[tool][:3, :3] @ np.asarray(value.get("tip", (0.0, 0.0, 0.0)), float)
                path = transform_points(geometry.pose[surface], points_S) - tip_W
                add(tool, Goal("stroke", {"path": path}))
            else:
                path = np.asarray(value["path"], float) - np.asarray(value.get("offset", (0.0, 0.0, 0.0)), float)
                add(name, Goal("stroke", {"path": path}))
        elif key == "poured_fraction":
            vessel = next((t for t in movers if t not in found), None)
            container = value.get("vessel") or value.get("container")
            if vessel is not None and container:
                add(vessel, Goal("pour", {"container": container, "particles": sorted(particles)}))
        elif key == "stacked":
            stack = list(value.get("objects", []))
            for below, above in zip(stack, stack[1:]):
                add(above, Goal("on_top", {"support": below}))
    for name in movers:
        if name in found:
            continue
        obj = task.scene.object(name)
        relation = next((r for r in task.relations if r.target == name and r.context), None)
        context = relation.context if relation else (task.context[0] if task.context else None)
        if obj.attached is not None:
            add(name, Goal("hinge", {}))
        elif context is not None:
            add(name, Goal("on_top", {"support": context}))
        else:
            add(name, Goal("shift", {}))
    return [(name, found[name]) for name in order]


class Planner:
    """Turns goals into nominal motion on a clock of ``T`` frames (see the module docstring)."""

    def __init__(self, task: TaskSpec, num_frames: int) -> None:
        self.task = task
        self.scene = task.scene
        self.geometry = SceneGeometry(task.scene)
        self.T = num_frames
        self.u = np.linspace(0.0, 1.0, num_frames) if num_frames > 1 else np.zeros(1)
        self.placed: dict[str, F] = {}  # goal poses of objects already moved (for stacking)
        self._parts: dict[str, Any] = {}

    # --- goal positions ----------------------------------------------------------------------

    def rest_z(self, name: str, surface_z: float) -> float:
        return surface_z + self.geometry.below(name) + 0.001

    def support_top(self, support: str) -> tuple[F, float]:
        """Centre xy and top z of a support, using its planned goal pose if it was moved."""
        if support in self.placed:
            shift = self.placed[support][:3] - self.geometry.pose[support][:3]
            return self.geometry.centre(support)[:2] + shift[:2], self.geometry.top(support) + shift[2]
        return self.geometry.centre(support)[:2], self.geometry.top(support)

    def goal_pose(self, name: str, goal: Goal, rng: np.random.Generator) -> tuple[F, float]:
        """Where a placing move ends: the object's origin ``(3,)`` in W and its turn about z
        (rad) from its initial orientation. ``inside`` and ``on_top`` goals rest where the body,
        lowered from above, first meets what is under it (:meth:`_drop`)."""
        g = self.geometry
        if goal.kind == "inside" and self.scene.object(goal.params["container"]).shape.type == "toaster":
            container = goal.params["container"]
            shape = self.scene.object(container).shape
            low, high = toaster_slots(shape)[int(rng.integers(shape.slots))]
            floor = 0.5 * shape.size[2] - shape.slot_size[2]
            slot_O = np.array([0.0, 0.5 * (low + high), floor + g.below(name) + 0.002])
            return transform_points(g.pose[container], slot_O[None])[0], 0.0  # a slice goes in square to its slot
        if goal.kind == "inside":
            return self.inside_pose(name, goal.params["container"], rng)
        yaw = float(rng.uniform(-0.35, 0.35))
        if goal.kind == "on_top":
            xy, top = self.support_top(goal.params["support"])
            xy = xy + rng.uniform(-0.15, 0.15, 2) * g.half_xy(goal.params["support"])
            return self._drop(name, self._turned(name, yaw), xy, self._others(name), top), yaw
        if goal.kind == "near":
            offset = rng.uniform(-0.3, 0.3, 3) * goal.params["tolerance_m"]
            offset[2] = 0.0
            return goal.params["position"] + offset, yaw
        # shift: a short move on the table
        angle = rng.uniform(0.0, 2.0 * np.pi)
        return g.pose[name][:3] + rng.uniform(0.12, 0.2) * np.array([np.cos(angle), np.sin(angle), 0.0]), yaw

    def _body(self, name: str, R_WO: F, position: F) -> list[Any]:
        """``name``'s convex parts placed with the rotation ``R_WO`` (3, 3) at ``position`` (3,)."""
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R_WO, position
        return place_parts(self._object_parts(name), X)

    def _object_parts(self, name: str) -> Any:
        """``name``'s convex parts in its frame, lowered once per plan."""
        if name not in self._parts:
            self._parts[name] = object_parts(self.scene.object(name))
        return self._parts[name]

    def _others(self, name: str) -> list[Any]:
        """The placed parts of the table and of every object but ``name``, what rides on it and
        the particles, each at its planned goal pose when it was moved, else its initial one."""
        g = self.geometry
        skip = {o.name for o in self.scene.objects if o.attached is not None and o.attached.parent == name}
        skip |= set(self.scene.all_particle_names()) | {name}
        return [table_part(self.scene.table)] + [
            part for other in self.scene.objects if other.name not in skip
            for part in place_parts(self._object_parts(other.name), pose_to_matrix(self.placed[other.name]) if other.name in self.placed
                                    else g.X[other.name])]

    def _turned(self, name: str, yaw: float) -> F:
        """``name``'s initial rotation turned by ``yaw`` about W's z."""
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ self.geometry.X[name][:3, :3]

    def _drop(self, name: str, R_WO: F, xy: F, others: list[Any], top: float) -> F:
        """The origin ``(3,)`` of ``name`` lowered at ``xy`` with rotation ``R_WO`` from above
        ``top`` (m) until it touches ``others``, 1 mm above that."""
        below = self.geometry.below(name)
        low, high = self.scene.table.height - 0.05 + below, top + below + 0.05
        for _ in range(DROP_STEPS):
            mid = 0.5 * (low + high)
            if penetration_depth(self._body(name, R_WO, np.array([*xy, mid])), others) > 1e-5:
                low = mid
            else:
                high = mid
        return np.array([*xy, high + 0.001])

    def _clearance(self, body: list[Any], others: list[Any]) -> float:
        """Smallest distance (m) between the placed parts ``body`` and ``others``, capped at
        :data:`INSIDE_CLEARANCE_M` (part pairs whose boxes lie farther apart are not measured)."""
        nearest = INSIDE_CLEARANCE_M
        if not body or not others:
            return float(nearest)
        lower_a, upper_a = np.array([a.lower for a in body]), np.array([a.upper for a in body])
        lower_b, upper_b = np.array([b.lower for b in others]), np.array([b.upper for b in others])
        # the pairs within the cap, in the order of a loop over body then others; the cap only shrinks
        near = ~(np.any(lower_a[:, None] > upper_b[None] + nearest, axis=2) | np.any(lower_b[None] > upper_a[:, None] + nearest, axis=2))
        for i, j in zip(*np.nonzero(near), strict=True):
            a, b = body[i], others[j]
            if np.any(a.lower > b.upper + nearest) or np.any(b.lower > a.upper + nearest):
                continue
            nearest = min(nearest, signed_distance(a, b))
        return float(nearest)

    def inside_pose(self, name: str, container: str, rng: np.random.Generator) -> tuple[F, float]:
        """A resting pose of ``name`` in ``container`` whose whole body, raised by
        :data:`INSIDE_CLEARANCE_M`, keeps that far from the container's walls and every other
        object: random places in the cavity's floor section (shrunk towards its middle) and turns
        of up to 0.35 rad are tried first, then any turn, each lowered until it rests
        (:meth:`_drop`) and kept only when it then stands on the cavity's floor with its centre
        in the cavity; failing those, the middle of the cavity."""
        cavity = container_cavity(self.scene.object(container))
        X_WC = self.geometry.X[container]
        if cavity.round:
            radius = float(cavity.radius_at(np.array(cavity.floor_z)))
            sections = [(-radius, radius, -radius, radius)]
        else:
            assert cavity.rects is not None
            sections = [tuple(float(v) for v in rect) for rect in cavity.rects]
        others = self._others(name)
        rim = float((X_WC @ np.array([0.0, 0.0, cavity.rim_z, 1.0]))[2])
        floor_z = float((X_WC @ np.array([0.0, 0.0, cavity.floor_z, 1.0]))[2])
        for attempt in range(INSIDE_ATTEMPTS):
            yaw = float(rng.uniform(-0.35, 0.35) if attempt < INSIDE_ATTEMPTS // 2 else rng.uniform(-np.pi, np.pi))
            x_low, x_high, y_low, y_high = sections[int(rng.integers(len(sections)))]
            shrink = 0.5 * (1.0 - attempt / INSIDE_ATTEMPTS)
            centre = np.array([0.5 * (x_low + x_high), 0.5 * (y_low + y_high)])
            xy_C = centre + shrink * rng.uniform(-0.5, 0.5, 2) * np.array([x_high - x_low, y_high - y_low])
            xy = (X_WC @ np.array([*xy_C, cavity.floor_z, 1.0]))[:2]
            R = self._turned(name, yaw)
            position = self._drop(name, R, xy, others, rim)
            body = self._body(name, R, position)
            centre_W = 0.5 * (np.min([b.lower for b in body], axis=0) + np.max([b.upper for b in body], axis=0))
            on_floor = position[2] <= floor_z + self.geometry.below(name) + 0.001 + FLOOR_TOLERANCE_M
            if not (on_floor and cavity.contains(transform_points(invert_pose(matrix_to_pose(X_WC)), centre_W[None]))[0]):
                continue  # it came to rest on the rim, a wall or something else, not on the cavity's floor
            clearance = self._clearance(self._body(name, R, position + np.array([0.0, 0.0, INSIDE_CLEARANCE_M])), others)
            if clearance >= INSIDE_CLEARANCE_M - 1e-12:
                return position, yaw
        # Nothing keeps its distance (a bowl nested in a bowl): the middle of the widest section,
        # where a round body rests on a ring of contacts instead of sliding down a wall.
        x_low, x_high, y_low, y_high = max(sections, key=lambda r: (r[1] - r[0]) * (r[3] - r[2]))
        xy = (X_WC @ np.array([0.5 * (x_low + x_high), 0.5 * (y_low + y_high), cavity.floor_z, 1.0]))[:2]
        return self._drop(name, self._turned(name, 0.0), xy, others, rim), 0.0

    def wrong_position(self, name: str, avoid: F, rng: np.random.Generator) -> F:
        """A resting place on the table at least 0.15 m (plus the object sizes) from ``avoid``
        ``(2,)`` and 0.08 m from other objects: a wrong goal."""
        g, table = self.geometry, self.scene.table
        centre, half = np.asarray(table.center), 0.5 * np.asarray(table.size) - 0.1
        others = [g.centre(o.name)[:2] for o in self.scene.objects if o.name != name]
        best, best_score = None, -np.inf
        for _ in range(32):
            xy = centre + rng.uniform(-1.0, 1.0, 2) * half
            clearance = min([np.linalg.norm(xy - c) for c in others], default=1.0)
            score = min(np.linalg.norm(xy - avoid) - 0.15, clearance - 0.08)
            if score > best_score:
                best, best_score = xy, score
            if score > 0:
                break
        assert best is not None
        return np.array([*best, self.rest_z(name, table.height)])

    # --- motion kinds ------------------------------------------------------------------------

    def place(self, name: str, goal_position: F, start: float, end: float, rng: np.random.Generator,
              yaw_rad: float, sink_m: float = 0.0, float_m: float = 0.0) -> Move:
        """Lift, carry and set down ``name`` at ``goal_position`` (m, W)."""
        g = self.geometry
        p0 = g.pose[name][:3]
        p1 = goal_position - np.array([0.0, 0.0, sink_m]) + np.array([0.0, 0.0, float_m])
        clear = g.highest({name}) + g.below(name) + 0.03
        apex = max(p0[2], p1[2], clear) + rng.uniform(0.05, 0.18)
        chord = p1[:2] - p0[:2]
        side = np.array([-chord[1], chord[0]]) / (np.linalg.norm(chord) + 1e-9)
        bulge = rng.uniform(-0.35, 0.35) * np.linalg.norm(chord)
        mid = 0.5 * (p0 + p1)
        mid[:2] += bulge * side
        mid[2] = apex
        lift0 = p0 + Z * (apex - p0[2]) * rng.uniform(0.5, 0.9)
        lift1 = p1 + Z * (apex - p1[2]) * rng.uniform(0.5, 0.9)
        control = np.stack([p0, lift0, mid, lift1, p1])
        power = float(np.clip(np.exp(rng.normal(0.0, 0.25)), 0.6, 1.6))
        s = slot_progress(self.u, start, end, power)
        poses = np.repeat(g.pose[name][None], self.T, axis=0)
        poses[:, :3] = bezier(control, s)
        poses[:, 3:] = quat_multiply(quat_from_rotvec(np.outer(s, Z * yaw_rad)), g.pose[name][3:])
        carry = np.sin(np.pi * s)
        return Move(name, "place", start, end, poses, self._top_grasp(name), carry, end,
                    goal={"position": p1.tolist(), "yaw_rad": yaw_rad})

    def _top_grasp(self, name: str) -> F:
        """The palm point in the object frame: just above the object's top at its centre."""
        g = self.geometry
        top_W = g.centre(name).copy()
        top_W[2] = g.top(name) + 0.015
        return transform_points(invert_pose(g.pose[name]), top_W[None])[0]

    def hinge(self, name: str, angle_rad: float, start: float, end: float, rng: np.random.Generator) -> Move:
        """Turn the hinged part ``name`` from its initial angle to ``angle_rad``."""
        obj = self.scene.object(name)
        assert obj.attached is not None
        a0 = obj.attached.initial_rad
        power = float(np.clip(np.exp(rng.normal(0.0, 0.2)), 0.7, 1.4))
        s = slot_progress(self.u, start, end, power)
        angles = a0 + (angle_rad - a0) * s
        reference = {o.name: pose_to_matrix(np.asarray(o.pose, float)) for o in self.scene.objects}
        parent = obj.attached.parent
        X_PL = np.linalg.inv(reference[parent]) @ reference[name]
        X_WP = self.geometry.X[parent]
        poses = np.stack([matrix_to_pose(X_WP @ hinge_transform(obj.attached, a) @ X_PL) for a in angles])
        # grasp the edge farthest from the hinge axis, on top
        anchor_W = transform_points(matrix_to_pose(X_WP), np.asarray(obj.attached.anchor)[None])[0]
        centre = self.geometry.centre(name)
        out = centre - anchor_W
        axis_W = X_WP[:3, :3] @ obj.attached.axis_unit()
        out -= axis_W * (out @ axis_W)
        grip_W = centre + 0.8 * out + Z * 0.015
        grasp_O = transform_points(invert_pose(poses[0]), grip_W[None])[0]
        return Move(name, "hinge", start, end, poses, grasp_O, np.sin(np.pi * s), end,
                    goal={"angle_rad": float(angle_rad)})

    def pour(self, name: str, target_xy: F, target_top: float, particles: list[str], start: float, end: float,
             rng: np.random.Generator, landing: Callable[[np.random.Generator], F]) -> Move:
        """Carry the vessel upright to just above where it pours, tilt its mouth over the
        container at ``target_xy`` (rim at ``target_top``) while lowering it those
        :data:`POUR_DROP_M`, hold, tilt back and put it back; ``landing(rng)`` gives where each
        particle comes to rest (m, W).

        At full tilt the lip (the vessel's inner rim towards the container, its lowest point)
        is 1-2.5 cm above the container's rim and 2-4 cm short of its axis, as a careful pour
        is: from higher up, particles that slide out of a vessel tipped past level leave it
        fast enough to fly over the container."""
        g = self.geometry
        p0 = g.pose[name][:3]
        away = p0[:2] - target_xy
        d = -away / (np.linalg.norm(away) + 1e-9)  # horizontal direction vessel -> container
        d3 = np.array([*d, 0.0])
        axis = np.cross(Z, d3)
        axis /= np.linalg.norm(axis)
        tilt = rng.uniform(1.9, 2.1)
        cavity = container_cavity(self.scene.object(name))
        lip_r = cavity.half_width_at(cavity.rim_z)
        R_tilt = quat_to_matrix(quat_from_rotvec(axis * tilt))
        lip = np.array([*(target_xy - d * rng.uniform(0.02, 0.04)), target_top + rng.uniform(0.01, 0.025)])
        pour_p = lip - R_tilt @ (lip_r * d3 + cavity.rim_z * Z)
        above = pour_p + Z * POUR_DROP_M
        back = p0 + np.array([*rng.uniform(-0.02, 0.02, 2), 0.0])
        span = end - start
        t_at, t_tilt, t_hold, t_back = (start + f * span for f in (0.3, 0.55, 0.68, 0.8))
        power = float(np.clip(np.exp(rng.normal(0.0, 0.2)), 0.7, 1.4))
        go = slot_progress(self.u, start, t_at, power)
        ret = slot_progress(self.u, t_back, end, power)
        tipped = slot_progress(self.u, t_at, t_tilt) - slot_progress(self.u, t_hold, t_back)
        apex = max(p0[2], above[2]) + rng.uniform(0.03, 0.1)

        def arc(a: F, b: F, s: F) -> F:
            return bezier(np.stack([a, a + Z * (apex - a[2]), b + Z * (apex - b[2]), b]), s)

        position = np.where((self.u <= t_back)[:, None], arc(p0, above, go) - np.outer(tipped, Z) * POUR_DROP_M,
                            arc(above, back, ret))
        angle = tilt * tipped
        poses = np.empty((self.T, 7))
        poses[:, :3] = position
        poses[:, 3:] = quat_multiply(quat_from_rotvec(np.outer(angle, axis)), g.pose[name][3:])
        riders = self._pour_particles(name, poses, particles, tipped, t_tilt, t_hold, rng, landing)
        carry = np.clip(np.sin(np.pi * go) + np.sin(np.pi * ret) + (self.u > t_at) * (self.u < t_back), 0.0, 1.0)
        # The hand holds the vessel's side, away from the container (its mouth stays free).
        side_W = g.centre(name) - d3 * (g.half_xy(name).max() + 0.015)
        side_O = transform_points(invert_pose(g.pose[name]), side_W[None])[0]
        return Move(name, "pour", start, end, poses, side_O, carry, t_hold,
                    riders=riders, goal={"pour_position": pour_p.tolist(), "tilt_rad": tilt})

    def _pour_particles(self, vessel: str, poses: F, particles: list[str], tilt_fraction: F, t_tilt: float,
                        t_hold: float, rng: np.random.Generator, landing: Callable[[np.random.Generator], F]) -> dict[str, F]:
        X_VW0 = invert_pose(self.geometry.pose[vessel])
        out: dict[str, F] = {}
        for name in particles:
            X_VP = compose_poses(X_VW0, self.geometry.pose[name])
            ride = compose_poses(poses, np.repeat(X_VP[None], self.T, axis=0))
            leave = rng.uniform(t_tilt - 0.02, t_hold)  # from just before full tilt to the end of the hold
            fall = rng.uniform(0.04, 0.08)
            land = landing(rng)
            i_leave = int(np.searchsorted(self.u, leave))
            track = ride.copy()
            if i_leave < self.T:
                start = ride[i_leave, :3]
                s = np.clip((self.u - leave) / fall, 0.0, 1.0)[:, None]
                arc = start + (land - start) * s
                arc[:, 2] = start[2] + (land[2] - start[2]) * s[:, 0] ** 2  # falling: slow, then fast
                after = self.u >= leave
                track[after, :3] = arc[after]
                track[after, 3:] = ride[i_leave, 3:]
            out[name] = track
        return out

    def stroke(self, name: str, path: F, start: float, end: float, rng: np.random.Generator) -> Move:
        """Carry a tool above ``path`` ``(n, 3)`` (tool positions, W), trace it, lift, put it back."""
        g = self.geometry
        p0 = g.pose[name][:3]
        span = end - start
        t_down, t_draw, t_up = (start + f * span for f in (0.3, 0.4, 0.75))
        hover = path[0] + Z * STROKE_LIFT_M
        apex = max(p0[2], hover[2]) + rng.uniform(0.03, 0.08)
        go = slot_progress(self.u, start, t_down)
        down = slot_progress(self.u, t_down, t_draw)
        draw = slot_progress(self.u, t_draw, t_up, float(np.clip(np.exp(rng.normal(0.0, 0.2)), 0.7, 1.4)))
        ret = slot_progress(self.u, t_up, end)
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        along = np.stack([np.interp(draw * length[-1], length, path[:, k]) for k in range(3)], axis=1)
        lifted = path[-1] + Z * STROKE_LIFT_M
        position = bezier(np.stack([p0, p0 + Z * (apex - p0[2]), hover + Z * (apex - hover[2]), hover]), go)
        position = np.where((self.u >= t_down)[:, None], hover + (path[0] - hover) * down[:, None], position)
        position = np.where((self.u >= t_draw)[:, None], along, position)
        back = bezier(np.stack([path[-1], lifted, lifted + Z * 0.05, p0 + Z * (apex - p0[2]), p0]), ret)
        position = np.where((self.u >= t_up)[:, None], back, position)
        poses = np.repeat(g.pose[name][None], self.T, axis=0)
        poses[:, :3] = position
        carry = ((self.u > start) & (self.u < end)).astype(float) * np.sin(np.pi * np.clip((self.u - start) / span, 0, 1))
        return Move(name, "stroke", start, end, poses, self._top_grasp(name), carry, t_up, goal={"path": path.tolist()})

    # --- riders and the whole plan -------------------------------------------------------------

    def children_follow(self, poses: dict[str, F], moved: set[str]) -> None:
        """Hinged children of moved objects keep their pose relative to the parent."""
        for obj in self.scene.objects:
            if obj.attached is None or obj.name in moved or obj.attached.parent not in moved:
                continue
            X_PC = compose_poses(invert_pose(self.geometry.pose[obj.attached.parent]), self.geometry.pose[obj.name])
            poses[obj.name] = compose_poses(poses[obj.attached.parent], np.repeat(X_PC[None], self.T, axis=0))
