"""``wall_clearance_m``: round containers' wall cells cut above the underside, so an upright
container stands on its bottom disc alone; the container's shape and its tilted contacts stay."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from caster_core.scene import BowlShape, BoxShape, BucketShape, ObjectSpec, PanShape, SceneSpec
from caster_core.shapes import object_parts, parts_contain
from caster_mujoco.model import lift_wall_cells

FPS = 24.0
CLEARANCE = 0.0005

MUG = ObjectSpec(name="mug", shape=BucketShape(type="bucket", radius_top=0.05, radius_bottom=0.045, height=0.09,
                                               thickness=0.004, segments=32),
                 pose=(0.45, 0.1, 0.045, 1, 0, 0, 0), mass_kg=0.3)
PAN = ObjectSpec(name="pan", shape=PanShape(type="pan", radius=0.1, wall_height=0.04, handle_length=0.1),
                 pose=(0.45, -0.15, 0.02, 1, 0, 0, 0), mass_kg=0.8)
BOWL = ObjectSpec(name="bowl", shape=BowlShape(type="bowl", radius=0.08, height=0.06), pose=(0.7, 0.0, 0.03, 1, 0, 0, 0))


def _samples(parts, seed: int) -> np.ndarray:
    """``(40000, 3)`` points: half in a box around the container, half in the 1 mm above its
    underside, where the cut is."""
    low = np.min([np.min(p.vertices, 0) for p in parts if p.vertices is not None], axis=0) - 0.01
    high = np.max([np.max(p.vertices, 0) for p in parts if p.vertices is not None], axis=0) + 0.01
    rng = np.random.default_rng(seed)
    underside = float(parts[0].X_OP[2]) - 0.5 * parts[0].size[1]
    slab_low, slab_high = low.copy(), high.copy()
    slab_low[2], slab_high[2] = underside, underside + 0.001
    return np.vstack([rng.uniform(low, high, (20_000, 3)), rng.uniform(slab_low, slab_high, (20_000, 3))])


@pytest.mark.parametrize("obj", [MUG, PAN], ids=["bucket", "pan"])
def test_the_cut_keeps_a_pan_or_bucket_shape(obj: ObjectSpec) -> None:
    """What the cut removes lies inside the bottom disc: the union of the parts is the same at
    every sampled point, while the wall cells no longer reach the underside."""
    parts = object_parts(obj)
    cut = lift_wall_cells(obj, parts, CLEARANCE)
    assert len(cut) == len(parts)
    points = _samples(parts, 0)
    inside = parts_contain(parts, points)
    assert inside.sum() > 5_000
    np.testing.assert_array_equal(parts_contain(cut, points), inside)
    underside = float(parts[0].X_OP[2]) - 0.5 * parts[0].size[1]
    walls = [p for p in cut[1:] if p.kind == "mesh"]
    assert walls and min(float(p.vertices[:, 2].min()) for p in walls) == pytest.approx(underside + CLEARANCE, abs=1e-12)
    assert min(float(p.vertices[:, 2].min()) for p in parts[1:] if p.kind == "mesh") == pytest.approx(underside, abs=1e-12)


def test_the_cut_of_a_bowl_is_its_lowest_half_millimetre() -> None:
    parts = object_parts(BOWL)
    cut = lift_wall_cells(BOWL, parts, CLEARANCE)
    points = _samples(parts, 1)
    differ = parts_contain(parts, points) != parts_contain(cut, points)
    underside = float(parts[0].X_OP[2]) - 0.5 * parts[0].size[1]
    assert differ.any() and float(points[differ, 2].max()) <= underside + CLEARANCE


def test_other_objects_and_zero_clearance_are_left_alone() -> None:
    box = ObjectSpec(name="box", shape=BoxShape(type="box", size=(0.05, 0.05, 0.05)), pose=(0.5, 0, 0.025, 1, 0, 0, 0))
    for obj, clearance in ((box, CLEARANCE), (MUG, 0.0)):
        parts = object_parts(obj)
        assert lift_wall_cells(obj, parts, clearance) is parts


def _table_contacts(simulator) -> dict[str, int]:
    """Contacts of each body with the table after 0.2 s of standing still."""
    model, data = simulator.model, mujoco.MjData(simulator.model)
    mujoco.mj_copyData(data, model, simulator.data)
    for _ in range(100):
        mujoco.mj_step(model, data)
    table = model.geom("table").id
    counts: dict[str, int] = {}
    for c in data.contact[: data.ncon]:
        pair = {int(c.geom1), int(c.geom2)}
        if table in pair:
            other = (pair - {table}).pop()
            name = model.body(model.geom_bodyid[other]).name
            counts[name] = counts.get(name, 0) + 1
    return counts


def test_upright_containers_stand_on_their_disc_and_rest_where_they_stand(make_simulator) -> None:
    """Upright, the wall cells no longer touch the table (the disc alone does), and the
    containers stand still exactly as with the uncut parts."""
    scene = SceneSpec(objects=(MUG, PAN, BOWL))
    with_walls = make_simulator(scene, wall_clearance_m=0.0)
    cut = make_simulator(scene, wall_clearance_m=CLEARANCE)
    before, after = _table_contacts(with_walls), _table_contacts(cut)
    for name in ("object/mug", "object/pan", "object/bowl"):
        assert before[name] > 16 and 0 < after[name] <= 8, (name, before, after)
    q = np.tile(cut.built.robot.home, (1, 24, 1))
    g = np.zeros((1, 24))
    for simulator in (with_walls, cut):
        result = simulator.rollout(q, g, FPS)
        assert not result.unstable[0]
        for m, obj in enumerate((MUG, PAN, BOWL)):
            np.testing.assert_allclose(result.object_poses[0, -1, m, :3], obj.pose[:3], atol=1e-3)


def test_a_tipped_bucket_still_lands_on_its_wall(make_simulator) -> None:
    """A bucket dropped on its side rests on its wall cells, not through the table: its axis
    ends up at its outer radius above the table, as with the uncut parts."""
    lying = MUG.model_copy(update={"pose": (0.5, 0.0, 0.08, float(np.cos(np.pi / 4)), float(np.sin(np.pi / 4)), 0.0, 0.0)})
    heights = []
    for clearance in (0.0, CLEARANCE):
        simulator = make_simulator(SceneSpec(objects=(lying,)), wall_clearance_m=clearance)
        result = simulator.rollout(np.tile(simulator.built.robot.home, (1, 36, 1)), np.zeros((1, 36)), FPS)
        assert not result.unstable[0]
        heights.append(float(result.object_poses[0, -1, 0, 2]))
    assert heights[0] > 0.035 and heights[1] == pytest.approx(heights[0], abs=2e-3)


def test_a_bowl_set_in_a_bowl_comes_to_rest(make_simulator) -> None:
    """The default cut: a small bowl set centred in a big bowl stays within a millimetre for 2 s
    (with the uncut wall cells it rocks on them by 5-9 mm on MuJoCo 4.0.1; 4.2.0 rests either way)."""
    small = ObjectSpec(name="small", shape=BowlShape(type="bowl", radius=0.055, height=0.045, thickness=0.004),
                       pose=(0.5, 0.11, 0.0275, 1, 0, 0, 0), mass_kg=0.15)
    big = ObjectSpec(name="big", shape=BowlShape(type="bowl", radius=0.095, height=0.065, thickness=0.004),
                     pose=(0.5, 0.11, 0.0325, 1, 0, 0, 0), mass_kg=0.35)
    simulator = make_simulator(SceneSpec(objects=(small, big)))
    assert simulator.config.wall_clearance_m == CLEARANCE
    q = np.tile(simulator.built.robot.home, (1, 49, 1))
    path = simulator.rollout(q, np.zeros((1, 49)), FPS).object_poses[0, 12:, 0, :3]  # after the first 0.5 s
    assert float(np.max(path.max(axis=0) - path.min(axis=0))) < 0.001
