"""Success predicates on hand-made pose arrays, composition and batching, name checks when a
task is built, particle groups, the task clock, the docs page, and a real MuJoCo rollout."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import TypeAdapter, ValidationError

from caster_core.cavities import container_cavity
from caster_core.errors import BadInputError, SpecError
from caster_core.geometry import compose_poses, matrix_to_pose, quat_from_rotvec
from caster_core.predicates import (
    PREDICATE_TYPES,
    HingeAnglePredicate,
    Predicate,
    SuccessReport,
    evaluate,
    evaluate_rollout,
)
from caster_core.scene import check_scene, initial_poses
from caster_core.specs import (
    BowlShape,
    BoxShape,
    CapsuleShape,
    ClockSpec,
    CylinderShape,
    HingeSpec,
    ObjectSpec,
    PanShape,
    ParticleGroup,
    RegionSpec,
    SceneSpec,
    TaskSpec,
)
from caster_core.tasks import TASK_HINT, validate_spec
from caster_core.testing.fixtures import tiny_task
from caster_core.types import RolloutBatch

ROOT = Path(__file__).resolve().parents[1]
PREDICATE = TypeAdapter(Predicate)
UP = (1.0, 0.0, 0.0, 0.0)


def obj(name: str, shape: object, pose: tuple[float, ...], **kw: object) -> ObjectSpec:
    return ObjectSpec(name=name, shape=shape, pose=pose, **kw)


def scene() -> SceneSpec:
    """Every kind of object the predicates need, at rest on a 1.2 m x 0.8 m table."""
    return SceneSpec(
        objects=(
            obj("banana", BoxShape(type="box", size=(0.04, 0.04, 0.04)), (0.30, 0.0, 0.02, *UP)),
            obj("pan", PanShape(type="pan", radius=0.10, wall_height=0.05, handle_length=0.1), (0.55, 0.20, 0.025, *UP)),
            obj("plate", BoxShape(type="box", size=(0.20, 0.20, 0.02)), (0.30, -0.25, 0.01, *UP)),
            obj("cube_a", BoxShape(type="box", size=(0.05, 0.05, 0.05)), (0.10, 0.30, 0.025, *UP)),
            obj("cube_b", BoxShape(type="box", size=(0.05, 0.05, 0.05)), (0.20, 0.30, 0.025, *UP)),
            obj("cube_c", BoxShape(type="box", size=(0.05, 0.05, 0.05)), (0.30, 0.30, 0.025, *UP)),
            obj("mug", CylinderShape(type="cylinder", radius=0.04, height=0.10), (0.80, 0.0, 0.05, *UP)),
            obj("chest", BoxShape(type="box", size=(0.20, 0.15, 0.10)), (0.75, -0.25, 0.05, *UP)),
            obj("lid", BoxShape(type="box", size=(0.20, 0.15, 0.01)), (0.75, -0.25, 0.105, *UP),
                attached=HingeSpec(parent="chest", axis=(0.0, -1.0, 0.0), anchor=(-0.1, 0.0, 0.05),
                                   range_rad=(0.0, 2.0))),
            obj("board", BoxShape(type="box", size=(0.30, 0.20, 0.01)), (0.50, -0.05, 0.005, *UP)),
            obj("pen", CapsuleShape(type="capsule", radius=0.006, length=0.10), (0.05, -0.30, 0.006,
                                                                                 *quat_from_rotvec([0.0, math.pi / 2, 0.0]))),
            obj("cup", BowlShape(type="bowl", radius=0.05, height=0.06), (0.05, 0.0, 0.03, *UP)),
        ),
        particles=(ParticleGroup(name="beans", count=10, radius=0.008, inside="cup"),),
    )


def task(success: object = None, **kw: object) -> TaskSpec:
    return TaskSpec(name="t", prompt="p", scene=scene(), targets=("banana",), irrelevant=("mug",), success=success, **kw)


def poses(t: TaskSpec, frames: int = 1, batch: int = 1, **moves: object) -> tuple[tuple[str, ...], np.ndarray]:
    """Names and poses ``(batch, frames, M, 7)`` of the task's objects at their initial poses,
    with ``moves[name]`` = a pose (7,) or an array broadcastable to (batch, frames, 7)."""
    names = t.scene.object_names()
    start = initial_poses(t.scene)
    out = np.stack([matrix_to_pose(start[n]) for n in names])
    out = np.broadcast_to(out, (batch, frames, len(names), 7)).copy()
    for name, pose in moves.items():
        out[:, :, names.index(name)] = np.broadcast_to(np.asarray(pose, float), (batch, frames, 7))
    return names, out


def judge(spec: dict, t: TaskSpec | None = None, forces: np.ndarray | None = None, **moves: object) -> SuccessReport:
    t = t or task()
    predicate = PREDICATE.validate_python(spec)
    names, p = poses(t, **moves)
    return evaluate(predicate, t, names, p, forces)


def at(x: float, y: float, z: float, q: tuple[float, ...] = UP) -> tuple[float, ...]:
    return (x, y, z, *q)


def pan_inner_radius() -> float:
    return float(container_cavity(scene().object("pan")).radius_at(np.array(0.0)))


# --- inside ---------------------------------------------------------------------------------------


def test_inside_passes_in_the_pan_and_names_the_distance_outside_the_rim():
    spec = {"type": "inside", "object": "banana", "container": "pan"}
    assert judge(spec, banana=at(0.55, 0.20, 0.025)).passed.all()
    report = judge(spec, banana=at(0.55 + pan_inner_radius() + 0.042, 0.20, 0.025))
    assert not report.passed[0]
    assert report.reasons[0] == ("inside(banana, pan): centre 4.2 cm outside the rim",)


def test_inside_above_the_rim_fails_unless_allowed_and_follows_a_tilted_container():
    spec = {"type": "inside", "object": "banana", "container": "pan"}
    high = at(0.55, 0.20, 0.025 + 0.025 + 0.03)  # 3 cm above the rim
    assert judge(spec, banana=high).reasons[0] == ("inside(banana, pan): centre 3.0 cm above the rim",)
    assert judge({**spec, "above_rim_m": 0.035}, banana=high).passed.all()
    carried = at(0.20, -0.10, 0.025, tuple(quat_from_rotvec([0.0, 0.0, 1.0])))  # the cavity moves with the pan
    assert judge(spec, pan=carried, banana=at(0.20, -0.10, 0.02)).passed.all()
    assert not judge(spec, pan=carried, banana=at(0.55, 0.20, 0.025)).passed[0]


def test_inside_needs_a_container_with_a_cavity():
    with pytest.raises(ValidationError, match=r"success.container: 'plate' is a box, which has no cavity"):
        task({"type": "inside", "object": "banana", "container": "plate"})


# --- on_top, stacked, upright, near_pose ---------------------------------------------------------------------


def test_on_top_passes_resting_and_fails_floating_sunk_or_beside():
    spec = {"type": "on_top", "object": "banana", "support": "plate"}
    assert judge(spec, banana=at(0.30, -0.25, 0.04)).passed.all()
    assert judge(spec, banana=at(0.30, -0.25, 0.09)).reasons[0] == (
        "on_top(banana, plate): 5.0 cm above 'plate' (gap limit 1.0 cm)",)
    assert judge(spec, banana=at(0.30, -0.25, 0.02)).reasons[0] == (
        "on_top(banana, plate): bottom 2.0 cm below the top of 'plate'",)
    assert judge(spec, banana=at(0.43, -0.25, 0.04)).reasons[0] == (
        "on_top(banana, plate): centre 3.0 cm beyond the edge of 'plate'",)
    assert judge({**spec, "overhang_m": 0.035}, banana=at(0.43, -0.25, 0.04)).passed.all()


def test_stacked_names_the_first_pair_that_fails():
    spec = {"type": "stacked", "objects": ["cube_a", "cube_b", "cube_c"]}
    good = {"cube_b": at(0.10, 0.30, 0.075), "cube_c": at(0.11, 0.30, 0.125)}
    assert judge(spec, **good).passed.all()
    report = judge(spec, **{**good, "cube_c": at(0.20, 0.30, 0.125)})
    assert report.reasons[0] == (
        "stacked([cube_a, cube_b, cube_c]): 'cube_c' on 'cube_b': centre 7.5 cm beyond the edge of 'cube_b'",)
    assert judge(spec).explain(0).endswith("'cube_b' on 'cube_a': centre 7.5 cm beyond the edge of 'cube_a'")


def test_upright_measures_the_tilt_of_the_chosen_axis():
    spec = {"type": "upright", "object": "mug", "max_tilt_deg": 15}
    tilted = at(0.8, 0.0, 0.05, tuple(quat_from_rotvec([math.radians(30.0), 0.0, 0.0])))
    assert judge(spec).passed.all()
    assert judge(spec, mug=tilted).reasons[0] == ("upright(mug): tilted 30.0° from vertical (limit 15°)",)
    lying = at(0.8, 0.0, 0.04, tuple(quat_from_rotvec([math.pi / 2, 0.0, 0.0])))
    assert judge({**spec, "axis": [0.0, 1.0, 0.0]}, mug=lying).passed.all()
    assert not judge({**spec, "axis": [0.0, -1.0, 0.0]}, mug=lying).passed[0]


def test_near_pose_in_the_world_and_relative_to_an_object_with_rotation():
    spec = {"type": "near_pose", "object": "banana", "position": [0.5, 0.0, 0.02], "tolerance_m": 0.02}
    assert judge(spec, banana=at(0.51, 0.0, 0.02)).passed.all()
    assert judge(spec, banana=at(0.53, 0.0, 0.02)).reasons[0] == (
        "near_pose(banana): 3.0 cm from the target position in W (tolerance 2.0 cm)",)
    assert judge({**spec, "axes": ["y", "z"]}, banana=at(0.53, 0.0, 0.02)).passed.all()
    relative = {"type": "near_pose", "object": "banana", "relative_to": "plate", "position": [0.0, 0.0, 0.03],
                "rotation": [1.0, 0.0, 0.0, 0.0], "rotation_tolerance_deg": 10}
    yaw = tuple(quat_from_rotvec([0.0, 0.0, 0.5]))
    moved_plate = at(0.1, 0.1, 0.01, yaw)
    assert judge(relative, plate=moved_plate, banana=at(0.1, 0.1, 0.04, yaw)).passed.all()
    report = judge(relative, plate=moved_plate, banana=at(0.1, 0.1, 0.04))
    assert report.reasons[0] == ("near_pose(banana, plate): 28.6° from the target orientation (tolerance 10°)",)


# --- poured_fraction and particles ------------------------------------------------------------------------


def test_particles_expand_into_spheres_that_fit_and_validate_again_unchanged():
    s = scene()
    names = s.particle_names("beans")
    assert names == tuple(f"beans_{i}" for i in range(10))
    beans = [s.object(n) for n in names]
    assert all(b.shape.type == "sphere" and b.shape.radius == 0.008 and b.mass_kg == 0.002 for b in beans)
    cavity = container_cavity(s.object("cup"))
    centres = np.array([b.pose[:3] for b in beans]) - np.array(s.object("cup").pose[:3])
    assert cavity.contains(centres).all()
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=-1) + np.eye(10)
    assert gaps.min() >= 0.016
    check_scene(s, tolerance_m=1e-6)  # no sphere touches another or the bowl's wall
    again = SceneSpec.model_validate(s.model_dump())
    assert again == s and len(again.objects) == len(s.objects)
    assert SceneSpec.model_validate_json(s.model_dump_json()) == s


def test_particles_in_a_region_and_errors_that_name_the_field():
    region = ParticleGroup(name="balls", count=8, radius=0.01, region=RegionSpec(center=(0.3, 0.3, 0.2), size=(0.05, 0.05, 0.05)))
    s = SceneSpec(particles=(region,))
    centres = np.array([o.pose[:3] for o in s.objects])
    assert len(centres) == 8 and np.all(np.abs(centres - (0.3, 0.3, 0.2)) <= 0.025 - 0.01 + 1e-12)
    with pytest.raises(ValidationError, match=r"only 8 spheres of radius 0.01 m fit in the region, not 9"):
        SceneSpec(particles=(region.model_copy(update={"count": 9}),))
    data = scene().model_dump()
    data["particles"][0]["count"] = 5000
    with pytest.raises(SpecError, match=r"scene: particles\[0\]\.count.*: Input should be less than or equal to 2000"):
        validate_spec(SceneSpec, data, "scene", TASK_HINT)
    data["particles"][0].update(count=500)
    with pytest.raises(SpecError, match=r"particles\[0\]\.count.*only \d+ spheres of radius 0.008 m fit in 'cup', not 500"):
        validate_spec(SceneSpec, data, "scene", TASK_HINT)
    data["particles"][0].update(count=10, inside="plate")
    with pytest.raises(SpecError, match=r"particles\[0\]\.inside.*'plate' is a box, which has no cavity"):
        validate_spec(SceneSpec, data, "scene", TASK_HINT)
    with pytest.raises(ValidationError, match="exactly one of inside"):
        ParticleGroup(name="x", count=1, radius=0.01)


def test_poured_fraction_counts_the_group_inside_the_vessel():
    t = task()
    spec = {"type": "poured_fraction", "group": "beans", "vessel": "pan", "min_fraction": 0.6}
    names = t.scene.particle_names("beans")
    in_pan = {n: at(0.55 + 0.015 * (i % 4) - 0.02, 0.20 + 0.015 * (i // 4) - 0.015, 0.01) for i, n in enumerate(names)}
    assert judge(spec, t, **in_pan).passed.all()
    spilled = {**in_pan, **{n: at(0.3, 0.3, 0.008) for n in names[:5]}}
    report = judge(spec, t, **spilled)
    assert report.reasons[0] == ("poured_fraction(beans -> pan): 5 of 10 (50%) inside 'pan', need >= 60%",)
    assert not judge({**spec, "vessel": "cup", "min_fraction": 0.1}, t, **in_pan).passed[0]
    assert judge({**spec, "vessel": "cup", "min_fraction": 1.0}, t).passed.all()  # still where they started
    with pytest.raises(ValidationError, match=r"success.group: no particle group named 'bean'; did you mean 'beans'\?"):
        task({**spec, "group": "bean"})


# --- hinge_angle --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("angle", [0.0, 0.4, 1.3, -0.3])
def test_hinge_angle_recovers_the_angle_from_the_poses_wherever_the_chest_is(angle):
    t = task()
    names = t.scene.object_names()
    opened = initial_poses(t.scene, {"lid": angle})
    base = np.stack([matrix_to_pose(opened[n]) for n in names])
    X_WN = np.array([0.1, -0.2, 0.0, *quat_from_rotvec([0.0, 0.0, 0.7])])  # carry the whole scene somewhere else
    moved = compose_poses(np.broadcast_to(X_WN, base.shape), base)
    predicate = HingeAnglePredicate(type="hinge_angle", object="lid", min_rad=angle - 0.01, max_rad=angle + 0.01)
    from caster_core.predicates import _Context

    ctx = _Context(t, names, moved[None, None], None)
    np.testing.assert_allclose(predicate.angles(ctx, np.array([0])), [[angle]], atol=1e-9)
    assert evaluate(predicate, t, names, moved[None, None]).passed.all()


def test_hinge_angle_reports_the_angle_and_needs_a_hinged_object():
    t = task()
    names = t.scene.object_names()
    opened = initial_poses(t.scene, {"lid": 0.5})
    p = np.stack([matrix_to_pose(opened[n]) for n in names])[None, None]
    spec = PREDICATE.validate_python({"type": "hinge_angle", "object": "lid", "min_rad": 1.2})
    assert evaluate(spec, t, names, p).reasons[0] == ("hinge_angle(lid): at 0.50 rad (28.6°), needs >= 1.20 rad",)
    with pytest.raises(ValidationError, match=r"success.object: 'chest' has no hinge \(hinged objects: \['lid'\]\)"):
        task({"type": "hinge_angle", "object": "chest", "min_rad": 1.0})
    with pytest.raises(ValidationError, match="give min_rad, max_rad or both"):
        PREDICATE.validate_python({"type": "hinge_angle", "object": "lid"})


# --- trace_matches ------------------------------------------------------------------------------------------


def pen_path(xs: np.ndarray, y: float, lift: float = 0.0) -> np.ndarray:
    """Pen poses ``(1, T, 7)`` whose tip (5 cm along the pen's -z) draws at board x, y."""
    board = scene().object("board").pose
    top = board[2] + 0.005
    return np.stack([at(board[0] + x, board[1] + y, top + 0.05 + lift) for x in xs])[None]


def test_trace_matches_a_synthetic_stroke_and_names_what_is_off():
    t = task()
    spec = {"type": "trace_matches", "tool": "pen", "tip": [0.0, 0.0, -0.05], "surface": "board",
            "stroke": [[-0.1, 0.0], [0.1, 0.0]]}
    xs = np.linspace(-0.1, 0.1, 40)
    assert judge(spec, t, frames=40, pen=pen_path(xs, 0.0)).passed.all()
    assert judge(spec, t, frames=40, pen=pen_path(xs, 0.03)).reasons[0] == (
        "trace_matches(pen, board): mean distance 3.0 cm (limit 1.0 cm), covers 0% of the stroke (need 80%)",)
    assert judge({**spec, "max_tolerance_m": 0.02}, t, frames=40, pen=pen_path(xs, 0.03)).reasons[0][0].startswith(
        "trace_matches(pen, board): mean distance 3.0 cm (limit 1.0 cm), max distance 3.0 cm (limit 2.0 cm), covers 0%")
    half = judge(spec, t, frames=40, pen=pen_path(np.linspace(-0.1, 0.0, 40), 0.0))
    assert half.reasons[0] == ("trace_matches(pen, board): covers 55% of the stroke (need 80%)",)
    assert judge(spec, t, frames=40, pen=pen_path(xs, 0.0, lift=0.03)).reasons[0] == (
        "trace_matches(pen, board): the tip never came within 1.0 cm of 'board'",)
    # the stroke is in the board's frame: turn the board and the pen path with it
    yaw = quat_from_rotvec([0.0, 0.0, math.pi / 2])
    board = np.array([*scene().object("board").pose[:3], *yaw])
    X_WB = np.broadcast_to(board, (1, 40, 7))
    tip_B = np.stack([at(x, 0.0, 0.005 + 0.05) for x in xs])[None]
    pen = compose_poses(X_WB, tip_B)
    assert judge(spec, t, frames=40, pen=pen, board=board).passed.all()


# --- max_force, nothing_off_table -------------------------------------------------------------------------------


def test_max_force_defaults_to_the_irrelevant_objects_and_the_task_limit():
    t = task()
    names = t.scene.object_names()
    forces = np.zeros((2, len(names)))
    forces[0, names.index("mug")] = 31.2
    forces[1, names.index("banana")] = 99.0  # a target may be pushed hard
    spec = {"type": "max_force"}
    report = judge(spec, t, forces=forces[:1])
    assert report.reasons[0] == ("max_force: peak contact force 31.2 N on 'mug' (limit 20 N)",)
    p = poses(t, batch=2)[1]
    both = evaluate(PREDICATE.validate_python(spec), t, names, p, forces)
    assert both.passed.tolist() == [False, True]
    assert judge({"type": "max_force", "limit_n": 40}, t, forces=forces[:1]).passed.all()
    assert not judge({"type": "max_force", "objects": ["banana"]}, t, forces=forces[1:]).passed[0]
    with pytest.raises(BadInputError, match="needs the peak contact forces"):
        judge(spec, t)


def test_nothing_off_table_catches_falling_and_leaving_the_edge():
    spec = {"type": "nothing_off_table"}
    assert judge(spec).passed.all()
    report = judge(spec, mug=at(0.8, 0.0, -0.30), banana=at(1.2, 0.0, 0.02))
    assert report.reasons[0] == (
        "nothing_off_table: 'banana' centre 10.0 cm beyond the table edge; 'mug' centre 30.0 cm below the table top",)
    assert judge({"type": "nothing_off_table", "objects": ["banana"]}, mug=at(0.8, 0.0, -0.3)).passed.all()
    t = task()
    spilled = {t.scene.particle_names("beans")[0]: at(0.5, 0.5, -0.5)}
    assert judge(spec, t, **spilled).passed.all()
    assert not judge({**spec, "include_particles": True}, t, **spilled).passed[0]


# --- when, composition, batching --------------------------------------------------------------------------------


def test_at_final_any_all():
    t = task()
    spec = {"type": "on_top", "object": "banana", "support": "plate"}
    path = np.array([at(0.30, -0.25, 0.04)] * 3 + [at(0.30, -0.25, 0.10)] * 2)[None]  # on the plate, then lifted
    names, p = poses(t, frames=5, banana=path)

    def run(when: str) -> SuccessReport:
        return evaluate(PREDICATE.validate_python({**spec, "at": when}), t, names, p)

    assert run("final").reasons[0] == ("on_top(banana, plate): 6.0 cm above 'plate' (gap limit 1.0 cm)",)
    assert run("any").passed.all()
    assert run("all").reasons[0] == ("on_top(banana, plate): 6.0 cm above 'plate' (gap limit 1.0 cm) at frame 3 (0.12 s)",)
    never = np.array([at(0.30, -0.25, 0.10)] * 2 + [at(0.30, -0.25, 0.06)] + [at(0.30, -0.25, 0.12)] * 2)[None]
    names, p = poses(t, frames=5, banana=never)
    assert run("any").reasons[0] == (
        "on_top(banana, plate): never held (closest at frame 2 (0.08 s): 2.0 cm above 'plate' (gap limit 1.0 cm))",)


def test_composition_and_batching():
    t = task()
    inside = {"type": "inside", "object": "banana", "container": "pan"}
    upright = {"type": "upright", "object": "mug"}
    spec = {"type": "all", "of": [inside, {"type": "not", "of": upright}]}
    tipped_mug = at(0.8, 0.0, 0.04, tuple(quat_from_rotvec([math.pi / 2, 0.0, 0.0])))
    rows = [  # (banana, mug) per row
        (at(0.55, 0.20, 0.025), tipped_mug),
        (at(0.55, 0.20, 0.025), at(0.8, 0.0, 0.05)),
        (at(0.30, 0.0, 0.02), at(0.8, 0.0, 0.05)),
    ]
    names, p = poses(t, batch=3)
    for b, (banana, mug) in enumerate(rows):
        p[b, :, names.index("banana")] = banana
        p[b, :, names.index("mug")] = mug
    predicate = PREDICATE.validate_python(spec)
    report = evaluate(predicate, t, names, p)
    assert report.passed.tolist() == [True, False, False]
    assert report.reasons[0] == ()
    assert report.reasons[1] == ("not(upright(mug)): it held",)
    assert len(report.reasons[2]) == 2 and report.reasons[2][0].startswith("inside(banana, pan): centre")
    assert report.success_rate == pytest.approx(1 / 3) and report.explain(0) == "passed"
    for b in range(3):  # a row judged alone gets the same verdict
        alone = evaluate(predicate, t, names, p[b:b + 1])
        assert alone.passed[0] == report.passed[b] and alone.reasons[0] == report.reasons[b]
    either = PREDICATE.validate_python({"type": "any", "of": [inside, {"type": "near_pose", "object": "banana",
                                                                        "position": [0.3, 0.0, 0.02]}]})
    assert evaluate(either, t, names, p).passed.tolist() == [True, True, True]
    neither = PREDICATE.validate_python({"type": "any", "of": [inside, upright]})
    both_fail = p[2:3].copy()
    both_fail[:, :, names.index("mug")] = tipped_mug
    out = evaluate(neither, t, names, both_fail)
    assert out.reasons[0][0] == "any: none of 2 held" and out.reasons[0][2] == "upright(mug): tilted 90.0° from vertical (limit 10°)"
    assert out.reasons[0][1].startswith("inside(banana, pan): centre ")


def test_evaluate_checks_its_inputs():
    t = task()
    predicate = PREDICATE.validate_python({"type": "inside", "object": "banana", "container": "pan"})
    names, p = poses(t)
    with pytest.raises(BadInputError, match=r"object_poses must be \(B, T, 22, 7\)"):
        evaluate(predicate, t, names, p[0])
    with pytest.raises(BadInputError, match=r"the poses do not include \['pan'\]"):
        evaluate(predicate, t, [n for n in names if n != "pan"], np.delete(p, names.index("pan"), axis=2))
    with pytest.raises(BadInputError, match=r"peak_contact_force_n must be \(1, 22\)"):
        evaluate(predicate, t, names, p, np.zeros((1, 3)))


def test_rollouts_are_judged_and_unstable_rows_fail():
    t = task()
    names, p = poses(t, frames=2, batch=2)
    rollout = RolloutBatch(object_names=names, object_poses=p, ee_poses=np.tile(at(0.3, 0, 0.4), (2, 2, 1)),
                           joint_positions=np.zeros((2, 2, 7)), peak_contact_force_n=np.zeros((2, len(names))),
                           joint_limit_margin=np.ones(2), unstable=np.array([False, True]))
    predicate = PREDICATE.validate_python({"type": "nothing_off_table"})
    report = evaluate_rollout(predicate, t, rollout)
    assert report.passed.tolist() == [True, False] and report.reasons[1] == ("physics diverged",)


# --- names and the task format ---------------------------------------------------------------------------------


def test_a_misspelt_object_names_the_field_path_and_the_closest_object():
    with pytest.raises(ValidationError, match=r"success.object: no object named 'bananna' in the scene; did you mean 'banana'\?"):
        task({"type": "inside", "object": "bananna", "container": "pan"})
    data = task().model_dump()
    data["success"] = {"type": "all", "of": [{"type": "upright", "object": "mug"},
                                             {"type": "not", "of": {"type": "stacked", "objects": ["cube_a", "cube_bb"]}}]}
    with pytest.raises(SpecError) as err:
        validate_spec(TaskSpec, data, "task.yaml", TASK_HINT)
    assert str(err.value).startswith("task.yaml: success.of[1].of.objects[1]: no object named 'cube_bb' in the scene; "
                                     "did you mean 'cube_b'?")
    data["success"] = {"type": "insde", "object": "banana"}
    with pytest.raises(SpecError, match=r"task.yaml: success: .*'insde'"):
        validate_spec(TaskSpec, data, "task.yaml", TASK_HINT)
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        PREDICATE.validate_python({"type": "upright", "object": "mug", "max_tilt": 5})


def test_task_yaml_round_trip_with_success_and_clock():
    text = """
    name: pour
    prompt: pour the beans into the pan
    targets: [cup]
    clock: {num_frames: 49, fps: 24}
    horizon_s: 1.5
    success:
      type: all
      of:
        - {type: poured_fraction, group: beans, vessel: pan, min_fraction: 0.7}
        - {type: upright, object: cup, at: all, max_tilt_deg: 120}
    """
    data = yaml.safe_load(text)
    data["scene"] = scene().model_dump()
    t = TaskSpec.model_validate(data)
    assert t.clock.duration_s == 2.0 and t.clock.times_s()[-1] == 2.0
    assert t.success.of[0].min_fraction == 0.7 and t.success.of[1].at == "all"
    assert TaskSpec.model_validate(yaml.safe_load(yaml.safe_dump(t.model_dump(mode="json")))) == t
    with pytest.raises(ValidationError, match=r"horizon_s.*2.5 s is longer than the clock's duration \(49 frames at 24 fps = 2 s\)"):
        TaskSpec.model_validate({**data, "horizon_s": 2.5})
    assert TaskSpec(name="n", prompt="p", scene=scene(), targets=("banana",)).clock == ClockSpec(num_frames=121, fps=24.0)


def test_every_predicate_type_is_in_the_union_and_on_the_docs_page():
    text = (ROOT / "docs" / "tasks.md").read_text(encoding="utf-8")
    schema = PREDICATE.json_schema()
    assert sorted(schema["discriminator"]["mapping"]) == sorted(PREDICATE_TYPES)
    for name in PREDICATE_TYPES:
        assert f"### `{name}`" in text, f"docs/tasks.md has no section for {name}"
    assert "## The task suite" in text and "`caster tasks list`" in text


def test_the_docs_examples_validate():
    text = (ROOT / "docs" / "tasks.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```yaml\n(.*?)^```", text, re.S | re.M)
    seen = set()
    for body in blocks:
        data = yaml.safe_load(body)
        if "particles" in data:
            groups = [ParticleGroup.model_validate(g) for g in data["particles"]]
            assert groups[0].inside == "cup"
            continue
        if "scene" in data:  # the full task example
            t = TaskSpec.model_validate(data)
            assert t.success is not None
            continue
        predicate = PREDICATE.validate_python(data["success"])
        stack = [predicate]
        while stack:  # every type used, nested ones included
            p = stack.pop()
            seen.add(p.type)
            stack += [child for _, child in p.children()]
    assert seen == set(PREDICATE_TYPES)


# --- a real rollout --------------------------------------------------------------------------------------------


def test_a_mujoco_rollout_of_the_tiny_task_is_judged():
    pytest.importorskip("mujoco")
    from caster_core.registry import Registry

    registry = Registry.discover()
    if "mujoco" not in registry.names("simulator"):
        pytest.skip("the caster-mujoco plugin is not installed")
    t = tiny_task()
    simulator = registry.create("simulator", "mujoco")
    simulator.load(t.scene)
    try:
        home = simulator.built.robot.home
        rollout = simulator.rollout(np.tile(home, (2, 24, 1)), np.zeros((2, 24)), fps=t.clock.fps)
    finally:
        simulator.close()
    assert rollout.object_poses.shape == (2, 24, 3, 7)
    off = evaluate_rollout(PREDICATE.validate_python({"type": "nothing_off_table", "at": "all"}), t, rollout)
    assert off.passed.all(), off.reasons
    goal = evaluate_rollout(t.success, t, rollout)
    assert not goal.passed.any()
    for reasons in goal.reasons:
        assert len(reasons) == 1 and reasons[0].startswith("on_top(block, bowl): centre 17.0 cm beyond the edge of 'bowl'")
    near = PREDICATE.validate_python({"type": "near_pose", "object": "block", "relative_to": "bowl", "position": [0, 0, 0.045]})
    assert not evaluate_rollout(near, t, rollout).passed.any()
