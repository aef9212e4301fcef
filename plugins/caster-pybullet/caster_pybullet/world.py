"""A Bullet physics world built from a :class:`~caster_pybullet.plan.ScenePlan` in one client.

The robot is the robot description's URDF (the file the Pinocchio kinematics read) with its
visual elements removed, loaded with the URDF's inertias (``URDF_USE_INERTIA_FROM_FILE``); its
collision meshes become convex hulls. Bullet ignores URDF ``<mimic>`` tags, so a gear
constraint (``JOINT_GEAR``, ratio -1) couples the two finger joints; both fingers are driven
by position motors with half of ``gripper_force_n`` each. The arm joints are driven by
Bullet's position motors (``position_gain``, ``velocity_gain``, force up to the URDF effort).
The robot does not collide with itself. The table is a 4 cm static box whose top is the table
rectangle, the floor a plane 0.75 m below it. Objects are the plan's multibodies, each loaded
from a generated URDF (:func:`body_urdf`: one collision element per convex part, because
``createCollisionShapeArray`` keeps only the first 16 parts); a hinge's damping is Bullet's
joint damping (capped where Bullet's explicit damping would diverge, see :func:`stable_damping`),
its dry friction a velocity motor holding speed 0 with at most that torque, its range the
URDF joint limits.

Frames and quaternions: caster poses are ``[x, y, z, qw, qx, qy, qz]``; Bullet takes and
gives ``[qx, qy, qz, qw]``. Bullet reports a base at its inertial frame, so an object's pose
is ``X_WI * inv(X_LI) * X_LO``.

State. :meth:`PhysicsWorld.state` is a flat float vector: the robot's arm and finger joint
positions then velocities, then for each movable body its base inertial pose (position,
Bullet quaternion) and twist, then every hinge's angle and rate. :meth:`set_state` puts one
back; together with a fresh build (:meth:`build`) it fixes everything the next steps depend on.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import tempfile
from functools import cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import compose_poses, invert_pose, normalize_quat, quat_to_matrix
from caster_core.robots import RobotDescription
from caster_pybullet.bullet import pb
from caster_pybullet.plan import BodyPlan, LinkPlan, PartPlan, ScenePlan
from caster_pybullet.specs import PybulletConfig

F = NDArray[np.float64]

TABLE_THICKNESS_M = 0.04
FLOOR_BELOW_TABLE_M = 0.75
GEAR_MAX_FORCE_N = 200.0
GRAVITY = (0.0, 0.0, -9.81)


def to_bullet(q_wxyz: F) -> list[float]:
    """A caster quaternion ``[qw, qx, qy, qz]`` as Bullet's ``[qx, qy, qz, qw]``."""
    q = np.asarray(q_wxyz, float)
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def from_bullet(q_xyzw: F) -> F:
    """Bullet quaternions ``(..., 4)`` ``[qx, qy, qz, qw]`` as caster's ``[qw, qx, qy, qz]``."""
    q = np.asarray(q_xyzw, float)
    return np.concatenate([q[..., 3:4], q[..., :3]], axis=-1)


def pose_from_bullet(position: object, orientation: object) -> F:
    """A caster pose ``(7,)`` from Bullet's position and quaternion."""
    return np.concatenate([np.asarray(position, float), from_bullet(np.asarray(orientation, float))])


@cache
def cache_dir() -> Path:
    """This process's folder for generated URDF and OBJ files (removed at exit by the OS's tmp policy)."""
    return Path(tempfile.mkdtemp(prefix=f"caster-pybullet-{os.getpid()}-"))


@cache
def robot_urdf(robot: RobotDescription) -> str:
    """Path of the robot's URDF with absolute mesh paths and no visual elements."""
    text = re.sub(r"<visual\b.*?</visual>", "", robot.urdf_text(), flags=re.S)
    path = cache_dir() / f"{robot.name}.urdf"
    path.write_text(text, encoding="utf-8")
    return str(path)


def hull_obj(vertices: F) -> str:
    """Path of an OBJ file of the convex hull of ``vertices`` ``(N, 3)`` (faces included, so
    renderers can draw it); one file per distinct hull."""
    from caster_core.meshes import _coal_hull, _unique_rows

    points = np.ascontiguousarray(vertices, dtype=np.float64)
    path = cache_dir() / f"hull-{hashlib.sha1(points.tobytes()).hexdigest()[:20]}.obj"
    if not path.exists():
        hull = _coal_hull(_unique_rows(points))
        hull_points = np.asarray(hull.points(), float)
        centre = hull_points.mean(axis=0)
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in hull_points]
        for i in range(hull.num_polygons):
            tri = hull.polygons(i)
            a, b, c = int(tri[0]), int(tri[1]), int(tri[2])
            normal = np.cross(hull_points[b] - hull_points[a], hull_points[c] - hull_points[a])
            if normal @ (hull_points[a] - centre) < 0:  # outward winding
                b, c = c, b
            lines.append(f"f {a + 1} {b + 1} {c + 1}")
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
        tmp.replace(path)
    return str(path)


def rpy(q_wxyz: F) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (fixed axes x, y, z: ``R = Rz(yaw) Ry(pitch) Rx(roll)``) of a quaternion."""
    R = quat_to_matrix(normalize_quat(q_wxyz))
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])
    return 0.0, pitch, math.atan2(-R[0, 1], R[1, 1])


def _origin(pose: F) -> str:
    x, y, z = (repr(float(v)) for v in pose[:3])
    r, p, w = (repr(v) for v in rpy(pose[3:]))
    return f'<origin xyz="{x} {y} {z}" rpy="{r} {p} {w}"/>'


def _geometry(part: PartPlan) -> str:
    s = [repr(float(v)) for v in part.size]
    if part.kind == "box":
        return f'<box size="{s[0]} {s[1]} {s[2]}"/>'
    if part.kind == "cylinder":
        return f'<cylinder radius="{s[0]}" length="{s[1]}"/>'
    if part.kind == "capsule":
        return f'<capsule radius="{s[0]}" length="{s[1]}"/>'
    if part.kind == "sphere":
        return f'<sphere radius="{s[0]}"/>'
    if part.kind == "mesh":
        return f'<mesh filename="{hull_obj(part.vertices)}"/>'
    raise BadInputError(f"the pybullet twin has no geometry part of kind '{part.kind}'")


def _link_xml(index: int, link: LinkPlan, fixed: bool) -> str:
    i = link.inertia
    mass = 0.0 if fixed else link.mass_kg
    inertial = (f'<inertial>{_origin(link.X_LI)}<mass value="{mass!r}"/>'
                f'<inertia ixx="{float(i[0])!r}" iyy="{float(i[1])!r}" izz="{float(i[2])!r}" ixy="0" ixz="0" iyz="0"/></inertial>')
    collisions = "".join(f"\n  <collision>{_origin(p.X_LP)}<geometry>{_geometry(p)}</geometry></collision>" for p in link.parts)
    return f'<link name="link{index}">\n  {inertial}{collisions}\n</link>'


def body_urdf(body: BodyPlan) -> str:
    """Path of a URDF of one plan body: a link per object (its convex parts as collision
    elements, its principal inertia), a revolute joint per hinge (axis, range, the link frame
    at angle 0 in its parent's). One file per distinct body."""
    links = [_link_xml(k, link, body.fixed and k == 0) for k, link in enumerate(body.links)]
    joints = []
    for k, link in enumerate(body.links[1:], start=1):
        ax = " ".join(repr(float(v)) for v in link.axis_L)
        low, high = (repr(float(v)) for v in link.range_rad)
        joints.append(f'<joint name="hinge{k}" type="revolute"><parent link="link{link.parent}"/><child link="link{k}"/>'
                      f'{_origin(link.X_PL)}<axis xyz="{ax}"/><limit lower="{low}" upper="{high}" effort="1e6" velocity="1e3"/>'
                      "</joint>")
    # one element per line: Bullet's URDF reader fails on very long lines
    text = "\n".join(['<?xml version="1.0"?>', '<robot name="object">', *links, *joints, "</robot>", ""])
    path = cache_dir() / f"body-{hashlib.sha1(text.encode()).hexdigest()[:20]}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    return str(path)


def axis_inertia(link: LinkPlan) -> float:
    """The link's moment of inertia (kg m^2) about its hinge axis (through the link origin)."""
    R = quat_to_matrix(link.X_LI[3:])
    axis = np.asarray(link.axis_L, float)
    centre = np.asarray(link.X_LI[:3], float)
    off_axis = centre - (centre @ axis) * axis
    return float(axis @ (R @ np.diag(link.inertia) @ R.T) @ axis + link.mass_kg * off_axis @ off_axis)


def stable_damping(link: LinkPlan, timestep_s: float) -> float:
    """The hinge's damping (N m s/rad), capped at ``axis_inertia / timestep_s``: Bullet applies
    joint damping explicitly, which diverges once ``damping * dt`` exceeds about twice the
    inertia; at the cap one step already removes the hinge's whole rate."""
    return float(min(link.damping, axis_inertia(link) / timestep_s))


class PhysicsWorld:
    """A Bullet world of one plan in one client (see the module docstring)."""

    def __init__(self, client: int, plan: ScenePlan, config: PybulletConfig) -> None:
        self.client = client
        self.plan = plan
        self.config = config
        robot = plan.robot
        self.num_joints = robot.num_joints
        self.build()
        self.lower = np.array([self._joint_info[n][8] for n in robot.arm_joints])
        self.upper = np.array([self._joint_info[n][9] for n in robot.arm_joints])
        self.effort = np.array([self._joint_info[n][10] for n in robot.arm_joints])

    # --- building ----------------------------------------------------------------------------

    def build(self) -> None:
        """(Re)build the world from scratch: a fresh simulation, so nothing of an earlier
        rollout (contact caches, pair order) survives."""
        c, plan, config = self.client, self.plan, self.config
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(*GRAVITY, physicsClientId=c)
        pb.setPhysicsEngineParameter(fixedTimeStep=config.timestep_s, numSolverIterations=config.solver_iterations,
                                     numSubSteps=0, deterministicOverlappingPairs=1, physicsClientId=c)
        robot = plan.robot
        self.robot = pb.loadURDF(robot_urdf(robot), basePosition=list(plan.X_WB[:3]),
                                 baseOrientation=to_bullet(normalize_quat(plan.X_WB[3:])), useFixedBase=True,
                                 flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        self._joint_info = {}
        links = {}
        for j in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            info = pb.getJointInfo(self.robot, j, physicsClientId=c)
            self._joint_info[info[1].decode()] = info
            links[info[12].decode()] = j
        missing = [n for n in (*robot.arm_joints, *robot.finger_joints) if n not in self._joint_info]
        if missing or robot.tcp_frame not in links:
            raise BadInputError(f"robot '{robot.name}': the URDF lacks {missing or [robot.tcp_frame]}")
        self.arm = [int(self._joint_info[n][0]) for n in robot.arm_joints]
        self.fingers = [int(self._joint_info[n][0]) for n in robot.finger_joints]
        self.tcp_link = links[robot.tcp_frame]
        self.robot_joints = self.arm + self.fingers
        for j in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            pb.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=c)
        for finger in self.fingers:
            pb.changeDynamics(self.robot, finger, lateralFriction=config.finger_friction,
                              spinningFriction=config.finger_spinning_friction,
                              frictionAnchor=1, physicsClientId=c)
        gear = pb.createConstraint(self.robot, self.fingers[0], self.robot, self.fingers[1], pb.JOINT_GEAR, [1, 0, 0],
                                   [0, 0, 0], [0, 0, 0], physicsClientId=c)
        pb.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=GEAR_MAX_FORCE_N, physicsClientId=c)

        table_z = plan.table_height - 0.5 * TABLE_THICKNESS_M
        table = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.5 * plan.table_size[0], 0.5 * plan.table_size[1],
                                                                  0.5 * TABLE_THICKNESS_M], physicsClientId=c)
        self.table = pb.createMultiBody(0.0, table, -1, [plan.table_center[0], plan.table_center[1], table_z],
                                        physicsClientId=c)
        pb.changeDynamics(self.table, -1, lateralFriction=plan.table_friction, physicsClientId=c)
        floor = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.floor = pb.createMultiBody(0.0, floor, -1, [0.0, 0.0, plan.table_height - FLOOR_BELOW_TABLE_M],
                                        physicsClientId=c)
        self.bodies = [self._add_body(body) for body in plan.bodies]
        self._movable = [(self.bodies[b], link) for b, link in plan.movable]
        self._link_plans = [plan.bodies[b].links[link] for b, link in plan.movable]
        # X_WO = (Bullet's pose of a base's inertial frame, or of a link's frame) * this offset
        self._offsets = np.array([compose_poses(invert_pose(p.X_LI), p.X_LO) if link == 0 else p.X_LO
                                  for (_, link), p in zip(self._movable, self._link_plans)]).reshape(-1, 7)
        # every (body id, bullet link index) of an object -> its index in object_names
        self.slot = {(self.bodies[b], link - 1): m for m, (b, link) in enumerate(plan.movable)}

    def _add_body(self, body: BodyPlan) -> int:
        c = self.client
        uid = pb.loadURDF(body_urdf(body), basePosition=[float(v) for v in body.X_WL[:3]],
                          baseOrientation=to_bullet(normalize_quat(body.X_WL[3:])), useFixedBase=body.fixed,
                          flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        for k, link in enumerate(body.links):
            index = k - 1
            dynamics = dict(lateralFriction=link.friction, spinningFriction=self.config.spinning_friction,
                            rollingFriction=self.config.rolling_friction, linearDamping=0.0, angularDamping=0.0)
            if index >= 0:
                dynamics["jointDamping"] = stable_damping(link, self.config.timestep_s)
            pb.changeDynamics(uid, index, physicsClientId=c, **dynamics)
            if index >= 0:
                pb.setJointMotorControl2(uid, index, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=link.hinge_friction,
                                         physicsClientId=c)
        return uid

    # --- state -------------------------------------------------------------------------------

    def initial_state(self) -> F:
        """The scene's start: arm at home, fingers open, objects at rest at their poses, hinges
        at their initial angles (the state right after :meth:`build`, with those set)."""
        c, robot = self.client, self.plan.robot
        for j, q in zip(self.arm, robot.home):
            pb.resetJointState(self.robot, j, float(q), 0.0, physicsClientId=c)
        for j in self.fingers:
            pb.resetJointState(self.robot, j, float(robot.finger_open_m), 0.0, physicsClientId=c)
        for uid, body in zip(self.bodies, self.plan.bodies):
            for k, link in enumerate(body.links[1:]):
                pb.resetJointState(uid, k, link.initial_rad, 0.0, physicsClientId=c)
        return self.state()

    def state(self) -> F:
        c = self.client
        joints = pb.getJointStates(self.robot, self.robot_joints, physicsClientId=c)
        parts = [np.array([s[0] for s in joints]), np.array([s[1] for s in joints])]
        for uid, body in zip(self.bodies, self.plan.bodies):
            if not body.fixed:
                position, orientation = pb.getBasePositionAndOrientation(uid, physicsClientId=c)
                linear, angular = pb.getBaseVelocity(uid, physicsClientId=c)
                parts.append(np.array([*position, *orientation, *linear, *angular], float))
            if len(body.links) > 1:
                hinge = pb.getJointStates(uid, list(range(len(body.links) - 1)), physicsClientId=c)
                parts.append(np.array([v for s in hinge for v in s[:2]], float))
        return np.concatenate(parts)

    def state_size(self) -> int:
        size = 2 * len(self.robot_joints)
        for body in self.plan.bodies:
            size += (0 if body.fixed else 13) + 2 * (len(body.links) - 1)
        return size

    def set_state(self, state: F) -> None:
        c = self.client
        state = np.asarray(state, float)
        if state.shape != (self.state_size(),):
            raise BadInputError(f"a pybullet state must have {self.state_size()} values for this scene, got {state.shape}")
        n = len(self.robot_joints)
        for k, j in enumerate(self.robot_joints):
            pb.resetJointState(self.robot, j, float(state[k]), float(state[n + k]), physicsClientId=c)
        i = 2 * n
        for uid, body in zip(self.bodies, self.plan.bodies):
            if not body.fixed:
                v = state[i:i + 13]
                pb.resetBasePositionAndOrientation(uid, list(v[:3]), list(v[3:7]), physicsClientId=c)
                pb.resetBaseVelocity(uid, list(v[7:10]), list(v[10:13]), physicsClientId=c)
                i += 13
            for k in range(len(body.links) - 1):
                pb.resetJointState(uid, k, float(state[i]), float(state[i + 1]), physicsClientId=c)
                i += 2
        # the motors start holding the state's joints
        self.command(state[:self.num_joints], state[self.num_joints:n].mean())

    # --- control and readout -----------------------------------------------------------------

    def command(self, q: F, finger_opening_m: float) -> None:
        """Hold the arm at ``q`` ``(J,)`` rad (clamped to the URDF limits) and each finger at
        ``finger_opening_m``."""
        c, config = self.client, self.config
        target = np.clip(q, self.lower, self.upper)
        pb.setJointMotorControlArray(
            self.robot, self.arm, pb.POSITION_CONTROL, targetPositions=[float(v) for v in target],
            targetVelocities=[0.0] * self.num_joints, forces=[float(v) for v in self.effort],
            positionGains=[config.position_gain] * self.num_joints, velocityGains=[config.velocity_gain] * self.num_joints,
            physicsClientId=c,
        )
        for finger in self.fingers:
            pb.setJointMotorControl2(self.robot, finger, pb.POSITION_CONTROL, targetPosition=float(finger_opening_m),
                                     force=0.5 * config.gripper_force_n, maxVelocity=config.gripper_speed_m_s,
                                     physicsClientId=c)

    def arm_positions(self) -> F:
        return np.array([s[0] for s in pb.getJointStates(self.robot, self.arm, physicsClientId=self.client)])

    def robot_velocities(self) -> F:
        return np.array([s[1] for s in pb.getJointStates(self.robot, self.robot_joints, physicsClientId=self.client)])

    def tcp_pose(self) -> F:
        state = pb.getLinkState(self.robot, self.tcp_link, computeForwardKinematics=1, physicsClientId=self.client)
        return pose_from_bullet(state[4], state[5])

    def link_pose(self, uid: int, link: int, plan: LinkPlan) -> F:
        """``X_WO`` ``(7,)`` of the object that is link ``link`` (0 = base) of body ``uid``."""
        c = self.client
        if link == 0:
            position, orientation = pb.getBasePositionAndOrientation(uid, physicsClientId=c)
            X_WL = compose_poses(pose_from_bullet(position, orientation), invert_pose(plan.X_LI))
        else:
            state = pb.getLinkState(uid, link - 1, computeForwardKinematics=1, physicsClientId=c)
            X_WL = pose_from_bullet(state[4], state[5])
        return compose_poses(X_WL, plan.X_LO)

    def object_poses(self) -> F:
        """``(M, 7)`` the movable objects' poses in ``W`` (``object_names`` order)."""
        if not self._movable:
            return np.zeros((0, 7))
        c = self.client
        raw = np.empty((len(self._movable), 7))
        for m, (uid, link) in enumerate(self._movable):
            if link == 0:
                position, orientation = pb.getBasePositionAndOrientation(uid, physicsClientId=c)
            else:
                state = pb.getLinkState(uid, link - 1, computeForwardKinematics=1, physicsClientId=c)
                position, orientation = state[4], state[5]
            raw[m, :3] = position
            raw[m, 3] = orientation[3]
            raw[m, 4:] = orientation[:3]
        return compose_poses(raw, self._offsets)

    def all_object_poses(self) -> F:
        """``(N, 7)`` every scene object's pose in ``W``, in scene order (fixtures included)."""
        out = {}
        for uid, body in zip(self.bodies, self.plan.bodies):
            for k, link in enumerate(body.links):
                out[link.scene_index] = self.link_pose(uid, k, link)
        return np.stack([out[i] for i in range(len(out))]) if out else np.zeros((0, 7))

    def object_speeds(self) -> tuple[F, F]:
        """Linear (m/s) and angular (rad/s) speeds ``(M,)`` of the movable objects."""
        c = self.client
        linear, angular = [], []
        for uid, link in self._movable:
            if link == 0:
                v, w = pb.getBaseVelocity(uid, physicsClientId=c)
            else:
                state = pb.getLinkState(uid, link - 1, computeLinkVelocity=1, physicsClientId=c)
                v, w = state[6], state[7]
            linear.append(math.hypot(*v))
            angular.append(math.hypot(*w))
        return np.asarray(linear), np.asarray(angular)
