"""caster_core.skill_planning: grounding on look-alikes, predicted effects (hinged children
included), effect collisions, the arm's world, and the skill table's demonstrated start."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.planning import SkillCall
from caster_core.skill_planning import (
    Candidate,
    SkillLibrary,
    after_effect,
    collision_world,
    effect_collisions,
    look_alikes,
    sweep_check,
)
from caster_core.skills import pose_to_9d
from caster_core.testing.fakes.planner import fake_block_world

IDENTITY_9D = pose_to_9d(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))


def _shift(dx: float, dy: float, dz: float) -> np.ndarray:
    return pose_to_9d(np.array([dx, dy, dz, 1.0, 0.0, 0.0, 0.0]))


def _ended(scene) -> Candidate:  # noqa: ANN001
    q = np.asarray(scene.q_start, float)[None]
    return Candidate(q, np.zeros(1), np.zeros(1), np.eye(4)[None], True)


def test_a_learned_call_applies_to_look_alike_movable_objects():
    mug_tree = pytest.importorskip("caster_tasks.domains.mug_tree")
    scene = mug_tree.MugTreeDomain().scene(5000, "lh")
    assert look_alikes(scene)["mug_short"] == ("mug_short", "mug_short_2")
    skills = {"pick[mug_short]": {}, "place[mug_short,peg_low_1]": {}, "place[mug_tall,peg_high_1]": {}}
    library = SkillLibrary.on(scene, None, None, skills)
    assert library.grounding[SkillCall.parse("pick[mug_short_2]")] == "pick[mug_short]"
    assert library.grounding[SkillCall.parse("place[mug_tall_2,peg_high_1]")] == "place[mug_tall,peg_high_1]"
    # fixed anchors stay themselves: no peg stands in for another
    assert SkillCall.parse("place[mug_short,peg_low_2]") not in library.grounding
    assert SkillCall.parse("pick[mug_tall]") not in library.grounding  # nothing learned on a tall mug's pick


def test_after_effect_moves_the_movable_entities_and_what_hangs_on_them():
    scene, _ = fake_block_world()
    scene = type(scene)(**{**scene.__dict__, "attached": {"crate": "block"}})
    state = scene.start()
    call = SkillCall.parse("place[block,pad_b]")
    after = after_effect(scene, state, call, np.stack([_shift(0.0, 0.0, 0.1), IDENTITY_9D]), np.eye(4), _ended(scene))
    assert after.poses_W["block"][2, 3] == pytest.approx(state.poses_W["block"][2, 3] + 0.1)
    assert after.poses_W["crate"][2, 3] == pytest.approx(state.poses_W["crate"][2, 3] + 0.1)  # hinged to the block
    assert np.array_equal(after.poses_W["pad_b"], state.poses_W["pad_b"])  # fixed: its row is ignored
    moved, _ = after.points_W(scene, ("block",))
    start, _ = state.points_W(scene, ("block",))
    assert np.allclose(moved[:, 2], start[:, 2] + 0.1, atol=1e-6)


def test_effect_collisions_name_what_the_moved_entity_lands_in():
    scene, _ = fake_block_world()
    state = scene.start()
    call = SkillCall.parse("place[block,pad_a]")
    crate = np.asarray(scene.poses_W["crate"])[:3, 3] - np.asarray(scene.poses_W["block"])[:3, 3]
    into_crate = after_effect(scene, state, call, np.stack([_shift(*crate), IDENTITY_9D]), np.eye(4), _ended(scene))
    assert effect_collisions(scene, state, into_crate, call) == ("crate",)
    sunk = after_effect(scene, state, call, np.stack([_shift(0.0, 0.0, -0.1), IDENTITY_9D]), np.eye(4), _ended(scene))
    assert effect_collisions(scene, state, sunk, call) == ("table",)
    still = after_effect(scene, state, call, np.stack([IDENTITY_9D, IDENTITY_9D]), np.eye(4), _ended(scene))
    assert effect_collisions(scene, state, still, call) == ()
    # face to face with the crate, 3 mm apart: a contact, which a 1 cm error in the prediction undoes
    beside = after_effect(scene, state, call, np.stack([_shift(*(crate + [0.043, 0.0, 0.0])), IDENTITY_9D]), np.eye(4), _ended(scene))
    assert effect_collisions(scene, state, beside, call) == ("crate",)
    assert effect_collisions(scene, state, beside, call, allowance_m=0.01) == ()
    assert effect_collisions(scene, state, into_crate, call, allowance_m=0.01) == ("crate",)  # no shift undoes that


def test_the_arms_world_leaves_out_what_it_already_overlaps():
    scene, _ = fake_block_world()
    state = scene.start()
    world = collision_world(scene, state, 0.01)
    assert not world.in_collision(np.asarray(state.q, float)[None])[0]
    without = collision_world(scene, state, 0.01, without=("crate", "block"))
    assert len(without.points_W) < len(world.points_W)


def test_the_sweep_asks_less_clearance_of_what_only_a_prediction_put_there():
    scene, _ = fake_block_world()
    state = scene.start()
    call = SkillCall.parse("place[block,pad_a]")
    moved = after_effect(scene, state, SkillCall.parse("place[crate,pad_b]"), np.stack([_shift(0.0, 0.0, 0.01), IDENTITY_9D]),
                         np.eye(4), _ended(scene))
    assert "crate" in moved.motions_W
    plain = sweep_check(scene, moved, call, 0.01)
    allowing = sweep_check(scene, moved, call, 0.01, predicted_allowance_m=0.02)
    assert len(plain.worlds) == 1 and [w.margin_m for w in allowing.worlds] == [0.01, pytest.approx(-0.01)]
    assert all(w.table_z is None for w in allowing.worlds)  # the table is exempt, as the fixed parts are
    # the crate's points are in the second world only; the block (the call's own) in neither
    crate, _ = moved.points_W(scene, ("crate",), whole=True)
    assert len(allowing.worlds[1].points_W) <= len(crate) and len(allowing.worlds[0].points_W) < len(plain.worlds[0].points_W)
    assert sweep_check(scene, state, call, 0.01, predicted_allowance_m=0.02).worlds[0].margin_m == 0.01  # nothing predicted yet
