"""The scene format: the table, the robot base, objects (primitives, parametric containers,
meshes), hinged parts, fixtures, colours and textures, and named cameras; all in the world
frame ``W`` (the robot base frame, z up), SI units.

Frames (one rule for every object): an object's frame ``O`` sits at the centre of the
object's body, z up in the object. Primitives are centred at their geometric centre;
containers at the centre of the body's bounding box (on the container's axis, halfway up, so
the bottom is at ``z = -height/2``; a pan's handle sticks out along ``+x`` and is not part of
that box); a mesh keeps the origin and axes of its file (scaled about that origin). So an
upright primitive or container of height ``h`` resting on the table has ``pose`` z =
``table.height + h/2``.

A hinged object's ``pose`` is its pose with every hinge at angle 0; :func:`initial_poses` gives
the poses with the initial angles applied. Geometry lives in :mod:`caster_core.shapes`
(convex parts), :mod:`caster_core.containers` and :mod:`caster_core.meshes`;
:func:`check_scene` runs the physical checks (files exist, nothing interpenetrates, nothing
below the table top) that a scene file gets when it is loaded.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from caster_core.errors import BadInputError, MissingFileError, SpecError
from caster_core.geometry import invert_pose, matrix_to_pose, pose_to_matrix, quat_from_rotvec, quat_to_matrix
from caster_core.specbase import FORMAT_VERSION, IDENTITY_POSE7, Pose7, StrictModel, Vec3
from caster_core.types import CameraIntrinsics

F = NDArray[np.float64]

#: Largest interpenetration (m) of two objects, or of an object and the table top, that
#: :func:`check_scene` lets pass: contact is fine, overlap is not.
OVERLAP_TOLERANCE_M = 0.002

UnitFloat = Annotated[float, Field(ge=0.0, le=1.0)]
Colour = Annotated[
    tuple[UnitFloat, UnitFloat, UnitFloat, UnitFloat],
    Field(description="Red, green, blue, alpha, each in [0, 1]."),
]
Segments = Field(
    default=None, ge=8, le=128,
    description="Wall segments around the axis; null = as many as keep the chord error under 1 mm (16 to 64).",
)


class FieldError(ValueError):
    """A validation error that knows the field it is about, relative to the model that raises
    it (``loc``), and the object or camera it concerns (``item``), so the YAML loader can
    print ``objects[3].attached.parent (object 'lid'): ...``."""

    def __init__(self, loc: tuple[str | int, ...], reason: str, item: str | None = None) -> None:
        super().__init__(reason)
        self.loc = loc
        self.reason = reason
        self.item = item


# --- primitives -------------------------------------------------------------------------------


class BoxShape(StrictModel):
    """A box centred on the object origin."""

    type: Literal["box"] = Field(description="Shape tag.")
    size: Vec3 = Field(description="Full edge lengths along the object's x, y, z (m).")

    @model_validator(mode="after")
    def _positive(self) -> BoxShape:
        if min(self.size) <= 0:
            raise FieldError(("size",), f"edge lengths must be positive, got {list(self.size)}")
        return self


class CylinderShape(StrictModel):
    """A cylinder along the object's z, centred on the origin."""

    type: Literal["cylinder"] = Field(description="Shape tag.")
    radius: float = Field(gt=0, description="Radius (m).")
    height: float = Field(gt=0, description="Full height along the object's z (m).")


class CapsuleShape(StrictModel):
    """A capsule along the object's z, centred on the origin."""

    type: Literal["capsule"] = Field(description="Shape tag.")
    radius: float = Field(gt=0, description="Radius (m).")
    length: float = Field(gt=0, description="Length of the cylindrical part along z (m).")


class SphereShape(StrictModel):
    """A sphere centred on the origin."""

    type: Literal["sphere"] = Field(description="Shape tag.")
    radius: float = Field(gt=0, description="Radius (m).")


class EllipsoidShape(StrictModel):
    """An ellipsoid centred on the origin, semi-axes along the object's axes."""

    type: Literal["ellipsoid"] = Field(description="Shape tag.")
    radii: Vec3 = Field(description="Semi-axes along the object's x, y, z (m).")

    @model_validator(mode="after")
    def _positive(self) -> EllipsoidShape:
        if min(self.radii) <= 0:
            raise FieldError(("radii",), f"semi-axes must be positive, got {list(self.radii)}")
        return self


class MeshShape(StrictModel):
    """A triangle mesh file, loaded with trimesh; the file's origin and axes are the object's."""

    type: Literal["mesh"] = Field(description="Shape tag.")
    path: Path = Field(description="Mesh file (STL, OBJ, PLY, GLB, ...), relative to the scene file.")
    scale: float = Field(default=1.0, gt=0, description="Uniform scale applied to the mesh about its origin.")
    convex_decomposition: bool = Field(
        default=False,
        description="Split a concave mesh into convex parts for collision; false = one part, the convex hull.",
    )
    resolution: int = Field(
        default=32, ge=8, le=64,
        description="Decomposition only: voxels along the mesh's longest side (accuracy about its side / resolution).",
    )
    max_parts: int = Field(default=32, ge=1, le=128, description="Decomposition only: at most this many convex parts.")


# --- parametric containers (lowered by caster_core.containers) --------------------------------


class PanShape(StrictModel):
    """A round pan: a flat bottom and a vertical wall, open at the top, with an optional
    straight handle along ``+x`` at the rim. Origin on the axis, halfway up the wall."""

    type: Literal["pan"] = Field(description="Shape tag.")
    radius: float = Field(gt=0, description="Outer radius of the wall (m).")
    wall_height: float = Field(gt=0, description="Height from the underside of the bottom to the rim (m).")
    wall_thickness: float = Field(default=0.004, gt=0, description="Thickness of the wall (m).")
    bottom_thickness: float = Field(default=0.004, gt=0, description="Thickness of the bottom (m).")
    handle_length: float = Field(default=0.0, ge=0, description="Handle length beyond the wall, along +x (m); 0 = none.")
    handle_width: float = Field(default=0.025, gt=0, description="Handle width along y (m).")
    handle_thickness: float = Field(default=0.012, gt=0, description="Handle thickness along z; its top is level with the rim (m).")
    segments: int | None = Segments

    @model_validator(mode="after")
    def _fits(self) -> PanShape:
        if self.wall_thickness >= self.radius:
            raise FieldError(("wall_thickness",), f"must be less than radius ({self.radius} m)")
        if self.bottom_thickness >= self.wall_height:
            raise FieldError(("bottom_thickness",), f"must be less than wall_height ({self.wall_height} m)")
        if self.handle_length > 0 and self.handle_thickness > self.wall_height:
            raise FieldError(("handle_thickness",), f"must not exceed wall_height ({self.wall_height} m)")
        return self


class BowlShape(StrictModel):
    """A round bowl: a flat base of ``bottom_radius`` whose wall curves out and up (a quarter
    ellipse in profile) to a vertical rim of ``radius``; a shell of ``thickness``. Origin on
    the axis, halfway up."""

    type: Literal["bowl"] = Field(description="Shape tag.")
    radius: float = Field(gt=0, description="Outer radius at the rim (m).")
    height: float = Field(gt=0, description="Height from the underside to the rim (m).")
    thickness: float = Field(default=0.004, gt=0, description="Shell thickness (m).")
    bottom_radius: float | None = Field(
        default=None, gt=0, description="Outer radius of the flat base (m); null = half of radius."
    )
    segments: int | None = Segments

    def base_radius(self) -> float:
        """The flat base's outer radius (m)."""
        return self.bottom_radius if self.bottom_radius is not None else 0.5 * self.radius

    @model_validator(mode="after")
    def _fits(self) -> BowlShape:
        rb = self.base_radius()
        if rb >= self.radius:
            raise FieldError(("bottom_radius",), f"must be less than radius ({self.radius} m)")
        a, b = self.radius - rb, self.height
        curvature_radius = min(a * a / b, b * b / a)  # smallest radius of curvature of the profile
        if self.thickness > 0.5 * curvature_radius or self.thickness >= 0.5 * self.height:
            limit = min(0.5 * curvature_radius, 0.5 * self.height)
            raise FieldError(("thickness",), f"too thick for this profile: at most {limit:.4g} m")
        return self


class BasketShape(StrictModel):
    """A box open at the top: a bottom and four walls around a box-shaped cavity. Origin at
    the centre of the outer box."""

    type: Literal["basket"] = Field(description="Shape tag.")
    inner_size: Vec3 = Field(description="The cavity's x, y, z extents (m); the outer box adds the walls and bottom.")
    wall_thickness: float = Field(default=0.005, gt=0, description="Thickness of the walls and the bottom (m).")

    @model_validator(mode="after")
    def _positive(self) -> BasketShape:
        if min(self.inner_size) <= 0:
            raise FieldError(("inner_size",), f"extents must be positive, got {list(self.inner_size)}")
        return self


class TrayShape(StrictModel):
    """A tray: a flat box open at the top, given by its outer size. Origin at the centre of
    the outer box."""

    type: Literal["tray"] = Field(description="Shape tag.")
    size: tuple[float, float] = Field(description="Outer extents along x and y (m).")
    height: float = Field(gt=0, description="Outer height, bottom to rim (m).")
    thickness: float = Field(default=0.004, gt=0, description="Thickness of the rim walls and the bottom (m).")

    @model_validator(mode="after")
    def _fits(self) -> TrayShape:
        if min(self.size) <= 2 * self.thickness:
            raise FieldError(("size",), f"each extent must exceed twice the thickness ({2 * self.thickness} m)")
        if self.height <= self.thickness:
            raise FieldError(("height",), f"must exceed thickness ({self.thickness} m)")
        return self


class HandleSpec(StrictModel):
    """A mug's handle on a bucket's wall, along the bucket's +x: a level bar at the top and at
    the bottom, joined by an upright outer bar, leaving an opening between handle and wall (a
    peg of a mug tree goes through it). Bars have a ``thickness`` x ``width`` section."""

    height: float = Field(gt=0, description="Outer height of the handle, top of the top bar to bottom of the bottom bar (m).")
    reach: float = Field(gt=0, description="How far the outer bar's outside stands off the wall, at the handle's centre height (m).")
    thickness: float = Field(default=0.008, gt=0, description="Bar thickness in the handle's plane (m).")
    width: float = Field(default=0.012, gt=0, description="Bar width along the bucket's y (m).")
    center_z: float = Field(default=0.0, description="Height of the handle's centre in the bucket's frame (m).")

    @model_validator(mode="after")
    def _opening(self) -> HandleSpec:
        if self.height <= 2 * self.thickness or self.reach <= self.thickness:
            raise FieldError(("thickness",), "leaves no opening: need height > 2 thickness and reach > thickness")
        return self


class BucketShape(StrictModel):
    """A bucket: a truncated-cone wall on a flat bottom, open at the top. Origin on the axis,
    halfway up. With a ``handle`` it is a mug."""

    type: Literal["bucket"] = Field(description="Shape tag.")
    radius_top: float = Field(gt=0, description="Outer radius at the rim (m).")
    radius_bottom: float = Field(gt=0, description="Outer radius at the bottom (m).")
    height: float = Field(gt=0, description="Height from the underside to the rim (m).")
    thickness: float = Field(default=0.004, gt=0, description="Thickness of the wall and the bottom (m).")
    segments: int | None = Segments
    handle: HandleSpec | None = Field(default=None, description="A mug's handle on the wall along +x; null = none.")

    @model_validator(mode="after")
    def _fits(self) -> BucketShape:
        if self.thickness >= min(self.radius_top, self.radius_bottom):
            raise FieldError(("thickness",), "must be less than both radii")
        if self.thickness >= self.height:
            raise FieldError(("thickness",), f"must be less than height ({self.height} m)")
        if self.handle is not None and abs(self.handle.center_z) + 0.5 * self.handle.height > 0.5 * self.height + 1e-9:
            raise FieldError(("handle", "height"), f"the handle reaches beyond the wall ({self.height} m high)")
        return self

    def radius_at(self, z: float) -> float:
        """Outer wall radius (m) at height ``z`` in the bucket's frame."""
        s = min(1.0, max(0.0, z / self.height + 0.5))
        return self.radius_bottom + s * (self.radius_top - self.radius_bottom)


class ToasterShape(StrictModel):
    """A toaster: a box with one or two slots open at the top, the slots' long side along x,
    side by side along y and centred. Origin at the centre of the outer box."""

    type: Literal["toaster"] = Field(description="Shape tag.")
    size: Vec3 = Field(description="Outer extents along x, y, z (m).")
    slot_size: Vec3 = Field(description="Each slot's length (x), width (y) and depth from the top (z) (m).")
    slots: Literal[1, 2] = Field(default=2, description="Number of slots.")
    slot_gap: float = Field(default=0.02, gt=0, description="Wall between the two slots along y (m).")

    @model_validator(mode="after")
    def _fits(self) -> ToasterShape:
        if min(self.size) <= 0 or min(self.slot_size) <= 0:
            raise FieldError(("slot_size",) if min(self.size) > 0 else ("size",), "extents must be positive")
        across = self.slots * self.slot_size[1] + (self.slots - 1) * self.slot_gap
        if self.slot_size[0] >= self.size[0] or across >= self.size[1] or self.slot_size[2] >= self.size[2]:
            raise FieldError(("slot_size",), f"the slots ({across:.4g} m across) must fit inside the box with walls left")
        return self


CONTAINER_TYPES = ("pan", "bowl", "basket", "tray", "bucket", "toaster")
PRIMITIVE_TYPES = ("box", "cylinder", "capsule", "sphere", "ellipsoid")

Shape = Annotated[
    BoxShape | CylinderShape | CapsuleShape | SphereShape | EllipsoidShape | MeshShape
    | PanShape | BowlShape | BasketShape | TrayShape | BucketShape | ToasterShape,
    Field(discriminator="type"),
]


# --- looks --------------------------------------------------------------------------------------


class ProceduralTexture(StrictModel):
    """A texture drawn from two colours; the simulator plugin maps it to its own material."""

    type: Literal["checker", "stripes", "noise"] = Field(
        description="checker: squares; stripes: bands along the object's x; noise: random cells."
    )
    colors: tuple[Colour, Colour] = Field(description="The two colours, RGBA in [0, 1].")
    period_m: float = Field(default=0.02, gt=0, description="Size of one square, band or cell on the surface (m).")
    seed: int = Field(default=0, ge=0, description="Seed of the noise pattern (unused by checker and stripes).")


class ImageTexture(StrictModel):
    """A texture from an image file (PNG, JPEG), wrapped around the object by the simulator."""

    type: Literal["image"] = Field(description="Texture tag.")
    path: Path = Field(description="Image file, relative to the scene file.")
    period_m: float = Field(default=0.1, gt=0, description="Surface length one copy of the image covers (m).")


Texture = Annotated[ProceduralTexture | ImageTexture, Field(discriminator="type")]


# --- objects ------------------------------------------------------------------------------------


class HingeSpec(StrictModel):
    """A revolute joint that attaches an object (a lid, a door) to its parent object."""

    parent: str = Field(min_length=1, description="Name of the object the hinge is fixed to.")
    axis: Vec3 = Field(description="Hinge axis in the parent's frame (normalized when used); the angle turns right-handed about it.")
    anchor: Vec3 = Field(description="A point on the hinge axis, in the parent's frame (m).")
    range_rad: tuple[float, float] = Field(default=(0.0, 0.5 * math.pi), description="Lowest and highest angle (rad).")
    initial_rad: float = Field(default=0.0, description="Angle at the start (rad); the object's pose is at angle 0.")
    damping: float = Field(default=0.0, ge=0, description="Viscous damping (N m s / rad).")
    friction: float = Field(default=0.0, ge=0, description="Dry friction torque (N m).")

    @model_validator(mode="after")
    def _ranges(self) -> HingeSpec:
        if math.hypot(*self.axis) < 1e-9:
            raise FieldError(("axis",), "the hinge axis must not be zero")
        low, high = self.range_rad
        if not low < high:
            raise FieldError(("range_rad",), f"the lowest angle must be below the highest, got {list(self.range_rad)}")
        if not low <= self.initial_rad <= high:
            raise FieldError(("initial_rad",), f"{self.initial_rad} is outside range_rad {list(self.range_rad)}")
        return self

    def axis_unit(self) -> F:
        """The unit hinge axis ``(3,)`` in the parent frame."""
        axis = np.asarray(self.axis, float)
        return axis / np.linalg.norm(axis)


class ObjectSpec(StrictModel):
    """A rigid object on the table: a free body, a fixture welded to the world, or a part
    hinged to another object."""

    name: str = Field(min_length=1, description="Unique object name, used by tasks and tracks.")
    shape: Shape = Field(description="Geometry of the object.")
    pose: Pose7 = Field(description="Initial pose X_WO in the world frame (for a hinged object: at hinge angle 0).")
    mass_kg: float = Field(default=0.1, gt=0, description="Mass (kg).")
    friction: float = Field(default=1.0, ge=0, description="Sliding friction coefficient.")
    rgba: Colour = Field(default=(0.7, 0.7, 0.7, 1.0), description="Colour, components in [0, 1].")
    texture: Texture | None = Field(default=None, description="Optional texture over the colour; null = plain colour.")
    fixed: bool = Field(
        default=False,
        description="A fixture welded to the world (not to the robot): it never moves but is still contacted.",
    )
    attached: HingeSpec | None = Field(default=None, description="Hinge to a parent object; null = not hinged.")

    @model_validator(mode="after")
    def _consistent(self) -> ObjectSpec:
        norm = math.sqrt(sum(c * c for c in self.pose[3:]))
        if abs(norm - 1.0) > 1e-3:
            raise FieldError(("pose",), f"the quaternion [qw, qx, qy, qz] must have unit length, got {norm:.6g}", self.name)
        if self.attached is not None and self.fixed:
            raise FieldError(("fixed",), "a hinged object moves with its hinge: it cannot also be fixed", self.name)
        return self


# --- table, robot, cameras ------------------------------------------------------------------------


class TableSpec(StrictModel):
    """The table top: an axis-aligned rectangle at ``height`` in ``W``."""

    size: tuple[float, float] = Field(default=(1.2, 0.8), description="Table top extent in x, y (m).")
    center: tuple[float, float] = Field(default=(0.5, 0.0), description="Table top centre in W, x, y (m).")
    height: float = Field(default=0.0, description="Height of the table top in W (m).")
    friction: float = Field(default=1.0, ge=0, description="Sliding friction of the top.")


class RobotSpec(StrictModel):
    """The robot arm and where its base stands."""

    name: str = Field(default="panda", description="Robot model by name (the Franka Panda for now).")
    base_pose: Pose7 = Field(default=IDENTITY_POSE7, description="X_WB, the robot base in the world frame.")


class IntrinsicsSpec(StrictModel):
    """Pinhole intrinsics in pixels (OpenCV: u right, v down)."""

    fx: float = Field(gt=0, description="Focal length along u (px).")
    fy: float = Field(gt=0, description="Focal length along v (px).")
    cx: float = Field(description="Principal point u (px).")
    cy: float = Field(description="Principal point v (px).")


def _fovy_deg(fy: float, height: float) -> float:
    return math.degrees(2.0 * math.atan(0.5 * height / fy))


class CameraSpec(StrictModel):
    """A named pinhole camera; OpenCV axes (x right, y down, z forward).

    Two forms. Where: ``position`` + ``look_at`` (image x is horizontal in ``W``), or the exact
    ``pose`` X_WC. Lens: ``fovy_deg`` (square pixels, centred principal point), or the exact
    ``pinhole`` intrinsics. With ``pose``, ``position`` and ``look_at`` are filled in from it
    (the camera centre and a point 1 m along the optical axis); with ``pinhole``, ``fovy_deg`` is
    filled in (the vertical field of view of ``fy``). A scene written back out therefore has
    both, and both must agree. Use :meth:`X_WC` and :meth:`intrinsics` for the exact camera.
    """

    name: str = Field(min_length=1, description="Camera name.")
    width: int = Field(default=640, gt=0, description="Image width (px).")
    height: int = Field(default=480, gt=0, description="Image height (px).")
    fovy_deg: float = Field(
        default=45.0, gt=0, lt=180, description="Vertical field of view (deg); filled in from pinhole when it is given."
    )
    pinhole: IntrinsicsSpec | None = Field(
        default=None, description="Exact pinhole intrinsics (fx, fy, cx, cy in px); null = from fovy_deg."
    )
    position: Vec3 | None = Field(default=None, description="Camera centre in W (m); filled in from pose when it is given.")
    look_at: Vec3 | None = Field(
        default=None, description="Point in W the optical axis passes through (m); filled in from pose when it is given."
    )
    pose: Pose7 | None = Field(
        default=None, description="Exact camera pose X_WC (OpenCV axes); null = from position and look_at."
    )

    @model_validator(mode="before")
    @classmethod
    def _fill_derived(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            return data
        data = dict(data)
        pose = data.get("pose")
        try:
            if pose is not None and data.get("position") is None and data.get("look_at") is None:
                X_WC = pose_to_matrix(np.asarray(pose, float))
                data["position"] = tuple(float(c) for c in X_WC[:3, 3])
                data["look_at"] = tuple(float(c) for c in X_WC[:3, 3] + X_WC[:3, 2])
            lens = data.get("pinhole")
            if lens is not None and data.get("fovy_deg") is None:
                fy = lens.fy if isinstance(lens, IntrinsicsSpec) else float(lens["fy"])
                height = float(data.get("height", cls.model_fields["height"].default))
                data["fovy_deg"] = _fovy_deg(fy, height)
        except (TypeError, ValueError, KeyError, IndexError):
            pass  # malformed values: field validation reports them
        return data

    @model_validator(mode="after")
    def _one_form(self) -> CameraSpec:
        if self.position is None or self.look_at is None:
            field = "look_at" if self.position is not None else "position"
            raise FieldError((field,), "give position and look_at, or pose", self.name)
        axis = np.subtract(self.look_at, self.position)
        if np.linalg.norm(axis) < 1e-9:
            raise FieldError(("look_at",), "look_at must differ from position", self.name)
        if self.pose is not None:
            if abs(np.linalg.norm(self.pose[3:]) - 1.0) > 1e-3:
                raise FieldError(("pose",), "the quaternion [qw, qx, qy, qz] must have unit length", self.name)
            X_WC = pose_to_matrix(np.asarray(self.pose, float))
            same_centre = np.allclose(X_WC[:3, 3], self.position, atol=1e-6)
            same_axis = np.allclose(axis / np.linalg.norm(axis), X_WC[:3, 2], atol=1e-6)
            if not (same_centre and same_axis):
                raise FieldError(("pose",), "pose disagrees with position/look_at: give one form, not both", self.name)
        if self.pinhole is not None and abs(_fovy_deg(self.pinhole.fy, self.height) - self.fovy_deg) > 1e-6:
            raise FieldError(("pinhole",), "pinhole disagrees with fovy_deg: give one of them, not both", self.name)
        return self

    def intrinsics(self) -> CameraIntrinsics:
        """The pinhole intrinsics (px): ``pinhole`` exactly, or square pixels and a centred
        principal point from ``fovy_deg``."""
        if self.pinhole is not None:
            k = self.pinhole
            return CameraIntrinsics(fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy, width=self.width, height=self.height)
        return CameraIntrinsics.from_fov(self.width, self.height, math.radians(self.fovy_deg))

    def X_WC(self) -> F:
        """The camera pose ``(4, 4)`` in ``W``, OpenCV axes (x right, y down, z forward).

        From ``position``/``look_at``: image x is horizontal (``z_C x z_W``); when the optical
        axis is vertical, image up is world ``+x``."""
        if self.pose is not None:
            return pose_to_matrix(np.asarray(self.pose, float))
        return look_at_matrix(np.asarray(self.position, float), np.asarray(self.look_at, float))


def look_at_matrix(position: F, target: F) -> F:
    """``X_WC`` ``(4, 4)`` of a camera at ``position`` (m, ``W``) whose optical axis (+z)
    passes through ``target``: x right (horizontal), y down; a vertical axis gets image up
    along world +x."""
    z = np.asarray(target, float) - np.asarray(position, float)
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(x) < 1e-9:
        y = np.array([-1.0, 0.0, 0.0])
        x = np.cross(y, z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.stack([x, y, z], axis=1)
    X_WC[:3, 3] = position
    return X_WC


# --- the scene ----------------------------------------------------------------------------------


class RegionSpec(StrictModel):
    """An axis-aligned box in ``W``."""

    center: Vec3 = Field(description="Centre of the box in W (m).")
    size: Vec3 = Field(description="Full extents along W's x, y, z (m).")

    @model_validator(mode="after")
    def _positive(self) -> RegionSpec:
        if min(self.size) <= 0:
            raise FieldError(("size",), f"extents must be positive, got {list(self.size)}")
        return self


class ParticleGroup(StrictModel):
    """Many small spheres (grains, beans, balls) that start in a container or a box region.

    The scene expands a group into ``count`` ordinary sphere objects named ``<name>_<i>``
    (``i`` from 0) on a square lattice, ``2 radius + gap_m`` apart, filled layer by layer
    from the bottom, so a simulator sees plain spheres. Those names are reserved for the group.
    """

    name: str = Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$", description="Group name; its spheres are <name>_0, <name>_1, ...")
    count: int = Field(ge=1, le=2000, description="Number of spheres.")
    radius: float = Field(gt=0, description="Sphere radius (m).")
    mass_kg: float = Field(default=0.002, gt=0, description="Mass of one sphere (kg).")
    friction: float = Field(default=0.5, ge=0, description="Sliding friction coefficient of each sphere.")
    rgba: Colour = Field(default=(0.8, 0.6, 0.2, 1.0), description="Colour of the spheres, components in [0, 1].")
    inside: str | None = Field(
        default=None,
        description="Start in this container object's cavity (above its floor, clear of its walls, below its rim); "
        "null = in region.",
    )
    region: RegionSpec | None = Field(default=None, description="Start in this box in W; null = inside a container.")
    gap_m: float = Field(default=0.001, ge=0, description="Free space between neighbouring spheres, and to floor and walls (m).")

    @model_validator(mode="after")
    def _one_start(self) -> ParticleGroup:
        if (self.inside is None) == (self.region is None):
            raise FieldError(("inside",), "give exactly one of inside (a container object) and region (a box in W)", self.name)
        return self

    def names(self) -> tuple[str, ...]:
        """The names of the group's spheres, in order."""
        return tuple(f"{self.name}_{i}" for i in range(self.count))


def _name_of(item: Any) -> Any:
    return item.get("name") if isinstance(item, Mapping) else getattr(item, "name", None)


def _particle_centres(scene: SceneSpec, index: int, group: ParticleGroup) -> F:
    """Centres ``(count, 3)`` in ``W`` of the group's spheres; a :class:`FieldError` when
    they do not fit."""
    from caster_core.cavities import Cavity, container_cavity, lattice_in_cavity
    from caster_core.geometry import transform_points

    if group.region is not None:
        c, s = np.asarray(group.region.center, float), np.asarray(group.region.size, float)
        cavity = Cavity(-0.5 * s[2], 0.5 * s[2], rects=np.array([[-0.5 * s[0], 0.5 * s[0], -0.5 * s[1], 0.5 * s[1]]]))
        label = "the region"
        X_WO = np.array([*c, 1.0, 0.0, 0.0, 0.0])
    else:
        label = f"'{group.inside}'"
        try:
            container = scene.object(str(group.inside))
        except KeyError:
            raise FieldError(("particles", index, "inside"),
                             f"no object named '{group.inside}' (objects: {sorted(scene.object_names())})", group.name) from None
        try:
            cavity = container_cavity(container)
        except ValueError as exc:
            raise FieldError(("particles", index, "inside"), str(exc), group.name) from None
        X_WO = matrix_to_pose(initial_poses(scene)[container.name])
    centres_O = lattice_in_cavity(cavity, group.radius, group.count, group.gap_m)
    if len(centres_O) < group.count:
        raise FieldError(("particles", index, "count"),
                         f"only {len(centres_O)} spheres of radius {group.radius} m fit in {label}, not {group.count}",
                         group.name)
    return transform_points(X_WO, centres_O)


class SceneSpec(StrictModel):
    """A tabletop scene: the robot, the table, objects and cameras, all in the world frame W."""

    format: Literal[1] = Field(default=FORMAT_VERSION, description="Scene format version.")
    robot: RobotSpec = Field(default_factory=RobotSpec, description="The robot arm.")
    table: TableSpec = Field(default_factory=TableSpec, description="The table.")
    objects: tuple[ObjectSpec, ...] = Field(
        default=(), description="Objects in the scene (after validation: also every particle group's spheres)."
    )
    particles: tuple[ParticleGroup, ...] = Field(
        default=(), description="Groups of small spheres, expanded into objects named <group>_<i>."
    )
    cameras: tuple[CameraSpec, ...] = Field(default=(), description="Named cameras.")

    @model_validator(mode="wrap")
    @classmethod
    def _expand_particles(cls, data: Any, handler: Any) -> SceneSpec:
        """Validate, then append each particle group's spheres to ``objects`` (dropping any
        objects already named ``<group>_<i>``, so a dumped scene validates to the same scene)."""
        if isinstance(data, SceneSpec):
            return handler(data)
        if isinstance(data, Mapping) and data.get("particles"):
            groups = [g.name if isinstance(g, ParticleGroup) else (g.get("name") if isinstance(g, Mapping) else None)
                      for g in data["particles"]]
            patterns = [re.compile(rf"^{re.escape(g)}_\d+$") for g in groups if isinstance(g, str)]
            objects = data.get("objects") or ()
            if isinstance(objects, list | tuple):
                kept = [o for o in objects if not any(isinstance(_name_of(o), str) and p.match(_name_of(o)) for p in patterns)]
                data = {**data, "objects": kept}
        scene = handler(data)
        if not scene.particles:
            return scene
        spheres = []
        for i, group in enumerate(scene.particles):
            shape = SphereShape(type="sphere", radius=group.radius)
            for name, centre in zip(group.names(), _particle_centres(scene, i, group)):
                spheres.append(ObjectSpec(name=name, shape=shape, pose=(*(float(c) for c in centre), 1.0, 0.0, 0.0, 0.0),
                                          mass_kg=group.mass_kg, friction=group.friction, rgba=group.rgba))
        fields = {name: getattr(scene, name) for name in cls.model_fields}
        fields["objects"] = (*scene.objects, *spheres)
        return handler(fields)

    @model_validator(mode="after")
    def _unique_names(self) -> SceneSpec:
        for what, items in (("object", self.objects), ("camera", self.cameras)):
            names = [item.name for item in items]
            for i, name in enumerate(names):
                if name in names[:i]:
                    raise FieldError((f"{what}s", i, "name"), f"duplicate {what} name '{name}' (also {what}s[{names.index(name)}])")
        groups = [g.name for g in self.particles]
        for i, name in enumerate(groups):
            if name in groups[:i]:
                raise FieldError(("particles", i, "name"), f"duplicate particle group name '{name}'")
        self._check_hinges()
        return self

    def _check_hinges(self) -> None:
        index = {o.name: i for i, o in enumerate(self.objects)}
        for i, obj in enumerate(self.objects):
            if obj.attached is None:
                continue
            parent = obj.attached.parent
            where = ("objects", i, "attached", "parent")
            if parent == obj.name:
                raise FieldError(where, "an object cannot be hinged to itself", obj.name)
            if parent not in index:
                raise FieldError(where, f"no object named '{parent}' (objects: {sorted(index)})", obj.name)
            seen, current = {obj.name}, parent
            while current is not None:
                if current in seen:
                    raise FieldError(where, f"hinges form a loop through '{current}'", obj.name)
                seen.add(current)
                hinge = self.objects[index[current]].attached
                current = hinge.parent if hinge is not None else None

    def object_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    def particle_group(self, name: str) -> ParticleGroup:
        """The particle group called ``name``; KeyError if there is none."""
        for group in self.particles:
            if group.name == name:
                return group
        raise KeyError(name)

    def particle_names(self, group: str) -> tuple[str, ...]:
        """The object names of particle group ``group``'s spheres; KeyError if there is no such group."""
        return self.particle_group(group).names()

    def all_particle_names(self) -> frozenset[str]:
        """The object names of every particle group's spheres."""
        return frozenset(name for group in self.particles for name in group.names())

    def object(self, name: str) -> ObjectSpec:
        """The object called ``name``; KeyError if there is none."""
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(name)


# --- poses with hinges --------------------------------------------------------------------------


def hinge_transform(hinge: HingeSpec, angle_rad: float) -> F:
    """``(4, 4)`` rotation of the parent frame by ``angle_rad`` about the hinge axis through
    its anchor (both in the parent frame)."""
    R = quat_to_matrix(quat_from_rotvec(hinge.axis_unit() * angle_rad))
    anchor = np.asarray(hinge.anchor, float)
    H = np.eye(4)
    H[:3, :3] = R
    H[:3, 3] = anchor - R @ anchor
    return H


def _inverse(X: F) -> F:
    return pose_to_matrix(invert_pose(matrix_to_pose(X)))


def initial_poses(scene: SceneSpec, angles_rad: Mapping[str, float] | None = None) -> dict[str, F]:
    """Object name -> ``X_WO`` ``(4, 4)`` with each hinge at its initial angle (or at
    ``angles_rad[name]`` for the hinged objects named there). A hinged object keeps the pose
    relative to its parent that ``pose`` has at angle 0 and turns about the hinge."""
    angles = dict(angles_rad or {})
    by_name = {o.name: o for o in scene.objects}
    reference = {o.name: pose_to_matrix(np.asarray(o.pose, float)) for o in scene.objects}
    out: dict[str, F] = {}

    def pose_of(name: str) -> F:
        if name not in out:
            obj = by_name[name]
            if obj.attached is None:
                out[name] = reference[name]
            else:
                parent = obj.attached.parent
                X_PO = _inverse(reference[parent]) @ reference[name]
                angle = angles.get(name, obj.attached.initial_rad)
                out[name] = pose_of(parent) @ hinge_transform(obj.attached, angle) @ X_PO
        return out[name]

    for obj in scene.objects:
        pose_of(obj.name)
    return out


# --- files and physical checks ------------------------------------------------------------------


def item_label(kind: str, name: str | None) -> str:
    return f" ({kind} '{name}')" if name else ""


def field_message(source: str, loc: str, item: str | None, reason: str, kind: str = "object") -> str:
    """``source: objects[2].mass_kg (object 'pan'): reason``."""
    return f"{source}: {loc}{item_label(kind, item)}: {reason}"


def resolve_scene_paths(scene: SceneSpec, base_dir: Path) -> SceneSpec:
    """``scene`` with every relative mesh and texture path made absolute against ``base_dir``
    (the scene file's folder); other fields unchanged."""
    base_dir = Path(base_dir).resolve()

    def absolute(path: Path) -> Path:
        return path if path.is_absolute() else base_dir / path

    objects = []
    for obj in scene.objects:
        update: dict[str, Any] = {}
        if isinstance(obj.shape, MeshShape):
            update["shape"] = obj.shape.model_copy(update={"path": absolute(obj.shape.path)})
        if isinstance(obj.texture, ImageTexture):
            update["texture"] = obj.texture.model_copy(update={"path": absolute(obj.texture.path)})
        objects.append(obj.model_copy(update=update) if update else obj)
    return scene.model_copy(update={"objects": tuple(objects)})


def check_scene(
    scene: SceneSpec,
    base_dir: Path | None = None,
    source: str = "scene",
    prefix: str = "",
    tolerance_m: float = OVERLAP_TOLERANCE_M,
) -> None:
    """The physical checks of a scene, raising an error that names the object and the field
    (``{source}: {prefix}objects[i].field (object 'name'): ...``), exit code 2:

    - every mesh and texture file exists and loads (:class:`MissingFileError` / :class:`SpecError`);
    - no two objects' convex parts interpenetrate by more than ``tolerance_m`` at their
      initial poses (touching and resting are fine; an object inside a container's hollow is
      fine; an object and its hinge parent, and two fixtures, are not compared);
    - no movable object reaches more than ``tolerance_m`` below the table top within the top's
      footprint.

    Relative paths resolve against ``base_dir`` (default: the working directory).
    """
    from caster_core import shapes  # the geometry imports the scene models

    for i, obj in enumerate(scene.objects):
        if isinstance(obj.texture, ImageTexture):
            path = obj.texture.path if obj.texture.path.is_absolute() or base_dir is None else base_dir / obj.texture.path
            if not path.is_file():
                raise MissingFileError(
                    field_message(source, f"{prefix}objects[{i}].texture.path", obj.name, f"texture file not found: {path}")
                )
    parts = []
    for i, obj in enumerate(scene.objects):
        try:
            parts.append(shapes.shape_parts(obj.shape, base_dir))
        except MissingFileError as exc:
            raise MissingFileError(field_message(source, f"{prefix}objects[{i}].shape.path", obj.name, exc.message), exc.hint) from exc
        except BadInputError as exc:  # an unreadable or flat mesh
            raise SpecError(field_message(source, f"{prefix}objects[{i}].shape", obj.name, exc.message), exc.hint) from exc
    poses = initial_poses(scene)
    placed = [shapes.place_parts(p, poses[o.name]) for o, p in zip(scene.objects, parts)]

    table = scene.table
    for i, obj in enumerate(scene.objects):
        if obj.fixed:
            continue
        depth = shapes.depth_below_table(placed[i], table)
        if depth > tolerance_m:
            raise SpecError(
                field_message(source, f"{prefix}objects[{i}].pose", obj.name,
                              f"reaches {depth * 1000:.1f} mm below the table top (z = {table.height} m)"),
                "raise the object: a body resting on the table has its lowest point at the table height",
            )
    related = {frozenset((o.name, o.attached.parent)) for o in scene.objects if o.attached is not None}
    boxes = [shapes.placed_aabb(p) for p in placed]
    for j, b in enumerate(scene.objects):
        for i in range(j):
            a = scene.objects[i]
            if (a.fixed and b.fixed) or frozenset((a.name, b.name)) in related:
                continue
            if np.any(boxes[i][0] > boxes[j][1] + tolerance_m) or np.any(boxes[j][0] > boxes[i][1] + tolerance_m):
                continue
            depth = shapes.penetration_depth(placed[i], placed[j])
            if depth > tolerance_m:
                raise SpecError(
                    field_message(source, f"{prefix}objects[{j}].pose", b.name,
                                  f"objects '{a.name}' and '{b.name}' are inside each other by {depth * 1000:.1f} mm "
                                  f"at their initial poses (more than {tolerance_m * 1000:.0f} mm)"),
                    "move one of them: objects may touch or rest on each other, not overlap",
                )
