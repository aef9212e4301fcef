"""Scene -> MuJoCo model, built with ``MjSpec``.

The robot is the URDF of its :class:`~caster_core.robots.RobotDescription`, the very file the
Pinocchio kinematics read, compiled by MuJoCo's URDF importer with absolute mesh paths, static
links kept as bodies (so the TCP frame is a body) and visuals dropped (collision geometry is
also what renders). On top of it this module adds, all in the world frame ``W``:

- the robot base at ``scene.robot.base_pose`` (``X_WB``), gravity compensation on every
  robot body, a position actuator per arm joint (range = URDF limits, force = URDF effort) and
  one position actuator on a tendon that averages the two finger joints (which the URDF's
  mimic tag couples), pulling with at most ``gripper_force_n``;
- a table (a box whose top is at ``table.height``) and a floor plane 0.75 m below it;
- one body per scene object with one collision geom per convex part from
  :func:`caster_core.shapes.object_parts`, of uniform density and total mass ``mass_kg``:
  free-floating, welded to the world (``fixed``), or a child of its parent object's body
  turning on a hinge joint (``attached``: axis, anchor, range, damping, dry friction); a
  hinged part does not collide with its parent (MuJoCo's parent filter), only the range stops
  it; textures become materials (:mod:`caster_mujoco.looks`);
- the scene's cameras; sensors for the TCP pose and the contact forces the rollout reports.

Collision groups: the robot collides with objects and the table but not with itself;
objects collide with everything.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import (
    compose_poses,
    invert_pose,
    matrix_to_quat,
    normalize_quat,
    quat_to_matrix,
    transform_points,
)
from caster_core.meshes import hull_vertices
from caster_core.robots import RobotDescription, robot_description
from caster_core.shapes import GeomPart, object_parts
from caster_core.specs import CameraSpec, ObjectSpec, SceneSpec
from caster_mujoco.looks import add_material, add_texture
from caster_mujoco.specs import MujocoConfig

I = NDArray[np.int64]
F = NDArray[np.float64]

URDF_COMPILER = '<mujoco><compiler strippath="false" discardvisual="true" fusestatic="false"/></mujoco>'
TABLE_THICKNESS_M = 0.04
FLOOR_BELOW_TABLE_M = 0.75
ARM_ARMATURE = 0.1  # kg m^2: reflected rotor inertia of the Panda's joints; keeps stiff gains stable
HINGE_ARMATURE = 1e-4  # kg m^2: keeps light hinged lids and doors stable at a 2 ms step
GRIPPER_KP = 2000.0  # N/m on the finger-average tendon
GRIPPER_KV = 200.0  # N s/m: the fingers close at about GRIPPER_KP * 0.04 / GRIPPER_KV = 0.4 m/s
# kg, on each finger joint: reflected inertia of the hand's finger drive. GRIPPER_KV acts on a
# tendon that spans the two finger branches, and MuJoCo integrates such cross-branch velocity
# forces explicitly (4.2.0 changelog, bug fix 42; 4.0.x treated them partly implicitly, which
# hid this): closing together, each finger of mass m (0.015 kg) sees damping GRIPPER_KV / 2, an
# explicit step h is stable only while h * GRIPPER_KV / 2 / (m + armature) < 2 and rings above
# 1. Without armature that is 13 at 2 ms: the fingers chatter open at 2.3 m/s and never grip.
# With 0.2 kg it is 0.93 at 2 ms (stable up to a 4.3 ms step), on every integrator and version.
FINGER_ARMATURE = 0.2
OBJECT_SPIN_FRICTION = (0.005, 0.0001)  # torsional, rolling
PARTICLE_PRIORITY = 2  # a particle sphere's contact parameters win over whatever it touches (the pads have 1)
FINGER_SOLREF = (0.005, 1.0)  # stiff pads: a held object neither sinks into nor pivots between them
FINGER_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
ROBOT_RGBA = (0.92, 0.92, 0.92, 1.0)
FINGER_RGBA = (0.25, 0.25, 0.25, 1.0)

# Collision bitmasks: (contype, conaffinity). Contact when (t1 & a2) or (t2 & a1).
ROBOT_BITS = (2, 1)
WORLD_BITS = (1, 3)

_CONDATA_FOUND = 1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)
_CONDATA_FORCE = 1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE)
_REDUCE_MINDIST = 1
_REDUCE_NETFORCE = 3


@dataclass(frozen=True, eq=False)
class BuiltModel:
    """A compiled model and where the rollout finds things in it.

    ``arm_qpos``/``arm_dof`` ``(J,)`` addresses of the arm joints; ``lower``/``upper`` ``(J,)``
    their URDF limits (rad); ``object_qpos`` ``(M,)`` start of each free object's joint
    (position then scalar-first quaternion), -1 for hinged objects, whose pose is instead at
    ``object_sensor`` ``(M,)`` (7 sensor values, -1 for free objects); ``hinges`` hinged object
    -> (qpos address, initial angle rad); ``tcp_sensor`` start of 7 sensor values, TCP
    position and quaternion in ``W``; ``robot_force`` ``(M,)`` start of the 3-vector net
    contact force between object m and the robot; ``finger_found`` ``(M, 2)`` start of the
    contact counts between object m and the left/right finger; ``pair_force`` ``(M, M)`` start
    of the net contact force between objects m and k (-1 on the diagonal); ``geom_label``
    ``(ngeom,)`` segmentation label of each geom (scene object index + 1, 0 for the rest);
    ``cameras`` camera name -> MuJoCo camera id.
    """

    model: mujoco.MjModel
    robot: RobotDescription
    scene: SceneSpec
    arm_qpos: I
    arm_dof: I
    finger_qpos: I
    lower: F
    upper: F
    object_names: tuple[str, ...]
    object_qpos: I
    object_sensor: I
    hinges: dict[str, tuple[int, float]]
    tcp_sensor: int
    robot_force: I
    finger_found: I
    pair_force: I
    geom_label: NDArray[np.int32]
    labels: dict[int, str]
    cameras: dict[str, int]

    @property
    def num_joints(self) -> int:
        return int(self.arm_qpos.shape[0])

    @property
    def gripper_open_m(self) -> float:
        return float(self.robot.finger_open_m)


def _robot_spec(robot: RobotDescription) -> mujoco.MjSpec:
    text = robot.urdf_text()
    text, count = re.subn(r"(<robot\b[^>]*>)", r"\1" + URDF_COMPILER, text, count=1)
    if count != 1:
        raise BadInputError(f"robot '{robot.name}': {robot.urdf_path} has no <robot> element", "is it a URDF file?")
    try:
        return mujoco.MjSpec.from_string(text)
    except ValueError as exc:
        raise BadInputError(f"robot '{robot.name}': MuJoCo cannot read {robot.urdf_path}: {exc}") from exc


def _subtree(body: Any) -> list[Any]:
    out = [body]
    for child in body.bodies:
        out += _subtree(child)
    return out


def _add_camera(spec: mujoco.MjSpec, camera: CameraSpec) -> None:
    """The scene camera with its exact pose and intrinsics. MuJoCo cameras look along their -z
    with image up along +y; pinhole intrinsics go in as focal length and principal point in
    pixels (MuJoCo measures the principal point from the image centre, u to the left, v up)."""
    X_WC = camera.X_WC()
    quat = matrix_to_quat(X_WC[:3, :3] @ np.diag([1.0, -1.0, -1.0]))
    mj_camera = spec.worldbody.add_camera(name=f"camera/{camera.name}", pos=list(X_WC[:3, 3]), quat=list(quat),
                                          fovy=camera.fovy_deg)
    if camera.pinhole is not None:
        k = camera.intrinsics()
        mj_camera.resolution = [k.width, k.height]
        mj_camera.sensor_size = [k.width * 1e-5, k.height * 1e-5]  # any size: pixels are what count
        mj_camera.focal_pixel = [k.fx, k.fy]
        mj_camera.principal_pixel = [0.5 * k.width - k.cx, 0.5 * k.height - k.cy]


def _geom_type_and_size(part: GeomPart) -> tuple[Any, list[float]]:
    """MuJoCo geom type and size (half extents, half lengths) of a part."""
    s = list(part.size)
    gt = mujoco.mjtGeom
    if part.kind == "box":
        return gt.mjGEOM_BOX, [0.5 * v for v in s]
    if part.kind == "cylinder":
        return gt.mjGEOM_CYLINDER, [s[0], 0.5 * s[1], 0.0]
    if part.kind == "capsule":
        return gt.mjGEOM_CAPSULE, [s[0], 0.5 * s[1], 0.0]
    if part.kind == "sphere":
        return gt.mjGEOM_SPHERE, [s[0], 0.0, 0.0]
    if part.kind == "ellipsoid":
        return gt.mjGEOM_ELLIPSOID, s
    if part.kind == "mesh":
        return gt.mjGEOM_MESH, [0.0, 0.0, 0.0]
    raise BadInputError(f"unknown geometry part kind '{part.kind}'")


def _add_objects(spec: mujoco.MjSpec, scene: SceneSpec, clearance_m: float) -> None:
    """One body per object, parents before the parts hinged to them."""
    by_name = {o.name: o for o in scene.objects}
    particles = scene.all_particle_names()
    bodies: dict[str, Any] = {}

    def body_of(obj: ObjectSpec) -> Any:
        if obj.name in bodies:
            return bodies[obj.name]
        pose = np.asarray(obj.pose, float)
        if obj.attached is None:
            parent_body, X_PO = spec.worldbody, pose
        else:
            parent = by_name[obj.attached.parent]
            parent_body = body_of(parent)
            X_PO = compose_poses(invert_pose(np.asarray(parent.pose, float)), pose)
        body = parent_body.add_body(name=f"object/{obj.name}", pos=list(X_PO[:3]), quat=list(normalize_quat(X_PO[3:])))
        if obj.attached is not None:
            hinge = obj.attached
            X_OP = invert_pose(X_PO)
            body.add_joint(
                name=f"object/{obj.name}", type=mujoco.mjtJoint.mjJNT_HINGE,
                pos=list(transform_points(X_OP, np.asarray(hinge.anchor, float)[None])[0]),
                axis=list(quat_to_matrix(X_OP[3:]) @ hinge.axis_unit()),
                range=list(hinge.range_rad), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                damping=[hinge.damping, 0.0, 0.0], frictionloss=hinge.friction, armature=HINGE_ARMATURE,
            )
        elif not obj.fixed:
            body.add_freejoint(name=f"object/{obj.name}")
        _add_geoms(spec, body, obj, clearance_m)
        if obj.name in particles:
            _particle_contacts(body, obj)
        bodies[obj.name] = body
        return body

    for obj in scene.objects:
        body_of(obj)


def _particle_contacts(body: Any, obj: ObjectSpec) -> None:
    """A particle sphere's own friction holds in its every contact (MuJoCo otherwise takes the
    larger of two geoms' frictions, so a vessel's would win); with friction 0 it is frictionless,
    a contact of dimension 1 (one constraint row instead of three)."""
    for geom in body.geoms:
        geom.priority = PARTICLE_PRIORITY
        if obj.friction == 0.0:
            geom.condim = 1


ROUND_CONTAINERS = ("pan", "bowl", "bucket")
"""Containers lowered to a bottom disc (their first part) and a ring of convex wall cells."""


def lift_wall_cells(obj: ObjectSpec, parts: tuple[GeomPart, ...], clearance_m: float) -> tuple[GeomPart, ...]:
    """``parts`` of ``obj`` with, for a round container, each wall cell cut by the plane
    ``clearance_m`` above the container's underside (the bottom of its disc), keeping what
    lies above; other objects' parts are returned as they are.

    The wall cells of a pan or bucket start at the underside, at the edge of the bottom disc,
    so upright on a table each of them (16 to 64) adds its own contacts to the disc's. What
    the cut removes lies inside the disc for a pan and a bucket, so the union of the parts
    (the container's shape) is the same; for a bowl it is the lowest ``clearance_m`` of the
    shell where it leaves the base. Tilted, the walls touch the table as before.
    """
    if clearance_m <= 0 or getattr(obj.shape, "type", None) not in ROUND_CONTAINERS or not parts:
        return parts
    disc = parts[0]
    if disc.kind != "cylinder":
        return parts
    floor = float(disc.X_OP[2]) - 0.5 * float(disc.size[1]) + clearance_m
    out = [disc]
    for part in parts[1:]:
        if part.kind == "mesh" and part.vertices is not None and tuple(part.X_OP) == (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0):
            part = GeomPart("mesh", (), vertices=_clip_above(np.asarray(part.vertices, dtype=np.float64), floor))
        out.append(part)
    return tuple(out)


def _clip_above(vertices: F, z: float) -> F:
    """Vertices of the convex hull of ``vertices`` ``(N, 3)`` cut by the plane at height ``z``
    (the part at or above it): the vertices above, and where each segment between a vertex
    below and one above crosses the plane (the crossings of the hull's edges are among them,
    the others lie inside the cut hull). A hull entirely above is returned as it is."""
    low, high = vertices[vertices[:, 2] < z], vertices[vertices[:, 2] >= z]
    if low.shape[0] == 0 or high.shape[0] == 0:
        return vertices
    a, b = low[:, None, :], high[None, :, :]
    crossing = a + (z - a[..., 2:3]) / (b[..., 2:3] - a[..., 2:3]) * (b - a)
    crossing[..., 2] = z
    return hull_vertices(np.vstack([high, crossing.reshape(-1, 3)]))


def _add_geoms(spec: mujoco.MjSpec, body: Any, obj: ObjectSpec, clearance_m: float) -> None:
    parts = lift_wall_cells(obj, object_parts(obj), clearance_m)
    if not parts:
        raise BadInputError(f"object '{obj.name}' has no geometry parts", "check its shape")
    period_m = add_texture(spec, f"object/{obj.name}", obj.texture) if obj.texture is not None else None
    for k, part in enumerate(parts):
        name = f"object/{obj.name}/{k}"
        geom_type, size = _geom_type_and_size(part)
        geom = body.add_geom(
            name=name, type=geom_type, size=size,
            pos=list(part.X_OP[:3]), quat=list(normalize_quat(part.X_OP[3:])),
            rgba=list(obj.rgba), friction=[obj.friction, *OBJECT_SPIN_FRICTION],
            contype=WORLD_BITS[0], conaffinity=WORLD_BITS[1],
        )
        if part.kind == "mesh":
            spec.add_mesh(name=name, uservert=np.asarray(part.vertices, float).ravel().tolist())
            geom.meshname = name
        if period_m is not None:
            add_material(spec, name, f"object/{obj.name}", part, period_m, obj.rgba[3])
            geom.material = name
            geom.rgba = [1.0, 1.0, 1.0, obj.rgba[3]]


def _contact_sensor(spec: mujoco.MjSpec, name: str, body1: str, other: str, subtree: bool, data: int, reduce: int) -> None:
    sensor = spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT)
    sensor.objtype = mujoco.mjtObj.mjOBJ_BODY
    sensor.objname = body1
    sensor.reftype = mujoco.mjtObj.mjOBJ_XBODY if subtree else mujoco.mjtObj.mjOBJ_BODY
    sensor.refname = other
    sensor.intprm[0] = data
    sensor.intprm[1] = reduce
    sensor.intprm[2] = 1


def build_model(scene: SceneSpec, config: MujocoConfig) -> BuiltModel:
    """Compile ``scene`` into a MuJoCo model with the settings of ``config``."""
    robot = robot_description(scene.robot.name)
    J = robot.num_joints
    if len(config.arm_kp) != J:
        raise BadInputError(
            f"arm_kp has {len(config.arm_kp)} gains but robot '{robot.name}' has {J} arm joints",
            f"give one gain per joint: {', '.join(robot.arm_joints)}",
        )
    spec = _robot_spec(robot)
    spec.modelname = "caster_twin"
    spec.compiler.discardvisual = False  # the URDF's visuals are gone already; keep the materials added here
    option = spec.option
    option.timestep = config.timestep_s
    option.integrator = {
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    }[config.integrator]
    option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    option.impratio = config.impratio
    if config.sleep:
        option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)

    # --- robot ---------------------------------------------------------------------------
    base = spec.body(robot.base_link)
    if base is None or spec.body(robot.tcp_frame) is None:
        raise BadInputError(f"robot '{robot.name}': the URDF lacks the base link or the TCP frame '{robot.tcp_frame}'")
    base.pos = list(scene.robot.base_pose[:3])
    base.quat = list(normalize_quat(scene.robot.base_pose[3:]))
    robot_bodies = _subtree(base)
    finger_bodies: list[str] = []
    for joint_name in robot.finger_joints:
        joint = spec.joint(joint_name)
        if joint is None:
            raise BadInputError(f"robot '{robot.name}': the URDF has no finger joint '{joint_name}'")
        joint.armature = FINGER_ARMATURE
        finger_bodies.append(joint.parent.name)
    for body in robot_bodies:
        body.gravcomp = 1.0
        for geom in body.geoms:
            geom.contype, geom.conaffinity = ROBOT_BITS
            if body.name in finger_bodies:
                geom.friction = list(config.finger_friction)
                geom.condim = 4
                geom.priority = 1  # the pads' contact parameters win over the object's
                geom.solref = list(FINGER_SOLREF)
                geom.solimp = list(FINGER_SOLIMP)
                geom.rgba = list(FINGER_RGBA)
            else:
                geom.rgba = list(ROBOT_RGBA)
    for joint_name, kp in zip(robot.arm_joints, config.arm_kp):
        joint = spec.joint(joint_name)
        if joint is None:
            raise BadInputError(f"robot '{robot.name}': the URDF has no arm joint '{joint_name}'")
        joint.armature = ARM_ARMATURE
        effort = float(max(abs(joint.actfrcrange[0]), abs(joint.actfrcrange[1]))) or 1e3
        actuator = spec.add_actuator(name=f"arm/{joint_name}", target=joint_name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=float(kp), dampratio=config.arm_damping_ratio)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = list(joint.range)
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-effort, effort]
    tendon = spec.add_tendon(name="gripper")
    for joint_name in robot.finger_joints:
        tendon.wrap_joint(joint_name, 1.0 / len(robot.finger_joints))
    gripper = spec.add_actuator(name="gripper", target="gripper", trntype=mujoco.mjtTrn.mjTRN_TENDON)
    gripper.set_to_position(kp=GRIPPER_KP, kv=GRIPPER_KV)
    gripper.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    gripper.ctrlrange = [0.0, robot.finger_open_m]
    gripper.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    gripper.forcerange = [-config.gripper_force_n, config.gripper_force_n]

    # --- table, floor, light, cameras -----------------------------------------------------
    table = scene.table
    spec.worldbody.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.5 * table.size[0], 0.5 * table.size[1], 0.5 * TABLE_THICKNESS_M],
        pos=[table.center[0], table.center[1], table.height - 0.5 * TABLE_THICKNESS_M],
        friction=[table.friction, *OBJECT_SPIN_FRICTION], rgba=[0.62, 0.50, 0.38, 1.0],
        contype=WORLD_BITS[0], conaffinity=WORLD_BITS[1],
    )
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05],
        pos=[table.center[0], table.center[1], table.height - FLOOR_BELOW_TABLE_M], rgba=[0.45, 0.45, 0.48, 1.0],
        contype=WORLD_BITS[0], conaffinity=WORLD_BITS[1],
    )
    spec.worldbody.add_light(
        name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[table.center[0], table.center[1], table.height + 3.0],
        dir=[0.3, 0.2, -1.0], diffuse=[0.7, 0.7, 0.7], specular=[0.1, 0.1, 0.1], castshadow=config.shadows,
    )
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]
    spec.visual.quality.offsamples = 0
    spec.visual.quality.shadowsize = 2048 if config.shadows else 0
    spec.visual.global_.offwidth = max([640, *(c.width for c in scene.cameras)])
    spec.visual.global_.offheight = max([480, *(c.height for c in scene.cameras)])
    for camera in scene.cameras:
        _add_camera(spec, camera)

    # --- objects and sensors --------------------------------------------------------------
    _add_objects(spec, scene, config.wall_clearance_m)
    movable = [o for o in scene.objects if not o.fixed]
    tcp_pos = spec.add_sensor(name="tcp/pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS)
    tcp_quat = spec.add_sensor(name="tcp/quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT)
    for sensor in (tcp_pos, tcp_quat):
        sensor.objtype = mujoco.mjtObj.mjOBJ_XBODY
        sensor.objname = robot.tcp_frame
    for obj in movable:
        body = f"object/{obj.name}"
        if obj.attached is not None:  # a hinged part's pose is not in qpos: sense it
            for kind, suffix in ((mujoco.mjtSensor.mjSENS_FRAMEPOS, "pos"), (mujoco.mjtSensor.mjSENS_FRAMEQUAT, "quat")):
                sensor = spec.add_sensor(name=f"pose/{obj.name}/{suffix}", type=kind)
                sensor.objtype = mujoco.mjtObj.mjOBJ_XBODY
                sensor.objname = body
        _contact_sensor(spec, f"force/{obj.name}/robot", body, robot.base_link, True, _CONDATA_FORCE, _REDUCE_NETFORCE)
        for side, finger in zip(("left", "right"), finger_bodies):
            _contact_sensor(spec, f"touch/{obj.name}/{side}", body, finger, False, _CONDATA_FOUND, _REDUCE_MINDIST)
    for m, a in enumerate(movable):
        for b in movable[m + 1:]:
            _contact_sensor(spec, f"force/{a.name}/{b.name}", f"object/{a.name}", f"object/{b.name}", False,
                            _CONDATA_FORCE, _REDUCE_NETFORCE)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise BadInputError(f"MuJoCo cannot compile the scene: {exc}", "check the object shapes and poses") from exc
    _set_masses(model, movable)
    return _index(model, robot, scene)


def _set_masses(model: mujoco.MjModel, movable: list[ObjectSpec]) -> None:
    """Scale each object's mass and inertia (computed by MuJoCo from its parts at uniform
    density) to its ``mass_kg``, then refresh the model's derived constants."""
    for obj in movable:
        body = model.body(f"object/{obj.name}").id
        scale = obj.mass_kg / float(model.body_mass[body])
        model.body_mass[body] *= scale
        model.body_inertia[body] *= scale
    mujoco.mj_setConst(model, mujoco.MjData(model))


def _sensor_adr(model: mujoco.MjModel, name: str) -> int:
    return int(model.sensor_adr[model.sensor(name).id])


def _index(model: mujoco.MjModel, robot: RobotDescription, scene: SceneSpec) -> BuiltModel:
    arm = [model.joint(name) for name in robot.arm_joints]
    movable = [o.name for o in scene.objects if not o.fixed]
    hinged = {o.name for o in scene.objects if o.attached is not None}
    M = len(movable)
    pos_sensor = {n: _sensor_adr(model, f"pose/{n}/pos") for n in hinged}
    if any(_sensor_adr(model, f"pose/{n}/quat") != pos_sensor[n] + 3 for n in hinged):
        raise RuntimeError("the pose sensors of a hinged object are not contiguous")
    if _sensor_adr(model, "tcp/quat") != _sensor_adr(model, "tcp/pos") + 3:
        raise RuntimeError("the TCP pose sensors are not contiguous")
    finger_found = np.array([[_sensor_adr(model, f"touch/{n}/{side}") for side in ("left", "right")] for n in movable],
                            dtype=np.int64).reshape(M, 2)
    pair = np.full((M, M), -1, dtype=np.int64)
    for m in range(M):
        for k in range(m + 1, M):
            pair[m, k] = pair[k, m] = _sensor_adr(model, f"force/{movable[m]}/{movable[k]}")
    geom_label = np.zeros(model.ngeom, dtype=np.int32)
    for index, obj in enumerate(scene.objects):
        body_id = model.body(f"object/{obj.name}").id
        geom_label[model.geom_bodyid == body_id] = index + 1
    return BuiltModel(
        model=model,
        robot=robot,
        scene=scene,
        arm_qpos=np.array([j.qposadr[0] for j in arm], dtype=np.int64),
        arm_dof=np.array([j.dofadr[0] for j in arm], dtype=np.int64),
        finger_qpos=np.array([model.joint(n).qposadr[0] for n in robot.finger_joints], dtype=np.int64),
        lower=np.array([j.range[0] for j in arm], dtype=np.float64),
        upper=np.array([j.range[1] for j in arm], dtype=np.float64),
        object_names=tuple(movable),
        object_qpos=np.array([-1 if n in hinged else model.joint(f"object/{n}").qposadr[0] for n in movable], dtype=np.int64),
        object_sensor=np.array([pos_sensor.get(n, -1) for n in movable], dtype=np.int64),
        hinges={o.name: (int(model.joint(f"object/{o.name}").qposadr[0]), float(o.attached.initial_rad))
                for o in scene.objects if o.attached is not None},
        tcp_sensor=_sensor_adr(model, "tcp/pos"),
        robot_force=np.array([_sensor_adr(model, f"force/{n}/robot") for n in movable], dtype=np.int64),
        finger_found=finger_found,
        pair_force=pair,
        geom_label=geom_label,
        labels={index + 1: obj.name for index, obj in enumerate(scene.objects)},
        cameras={c.name: model.camera(f"camera/{c.name}").id for c in scene.cameras},
    )
