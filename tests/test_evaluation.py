"""The evaluation protocol: which candidates are executed, the perturbed evaluation world, and
the reported statistics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from caster_core.errors import BadInputError
from caster_core.evaluation import (
    DEFAULT_EVALUATION_WORLD,
    EvaluationWorldSettings,
    RunOutcome,
    draw_perturbation,
    execution_pool,
    perturb_scene,
    run_score,
    select_for_execution,
    standard_error,
    summarize,
    summarize_tasks,
)
from caster_core.geometry import compose_poses, invert_pose, quat_to_matrix
from caster_core.ranking import rank_order
from caster_core.scene import check_scene
from caster_core.specs import (
    BoxShape,
    CylinderShape,
    HingeSpec,
    ObjectSpec,
    PanShape,
    ParticleGroup,
    SceneSpec,
)
from caster_core.testing.fixtures import tiny_scene
from caster_core.types import OptHistory, OptResult

# --- selection -----------------------------------------------------------------------------


def opt_result(costs: list[float], violations: list[float], sort: bool = True) -> OptResult:
    """A result whose candidate ``i`` is the vector ``[i]``; sorted feasible-first like an
    optimizer's unless ``sort`` is false."""
    c, v = np.asarray(costs, float), np.asarray(violations, float)
    order = rank_order(c, v) if sort else np.arange(c.size)
    history = OptHistory(best_cost=[c.min()], best_violation=[0.0], mean_cost=[c.mean()],
                         feasible_fraction=[0.5], evaluations=[c.size])
    return OptResult(population=np.arange(c.size, dtype=float)[order, None], costs=c[order], violations=v[order],
                     best=[float(order[0])], best_cost=float(c[order[0]]), best_violation=float(v[order[0]]), history=history)


def candidates(result: OptResult, indices: np.ndarray) -> list[int]:
    return [int(result.population[i, 0]) for i in indices]


def test_infeasible_candidates_are_never_chosen() -> None:
    # The infeasible ones are far cheaper: a rule that looked at cost alone would pick them.
    costs = [0.01 * i for i in range(10)] + [5.0 + i for i in range(10)]
    violations = [0.5] * 10 + [0.0] * 10
    result = opt_result(costs, violations)
    for seed in range(200):
        chosen = candidates(result, select_for_execution(result, seed=seed))
        assert len(chosen) == 3 and len(set(chosen)) == 3
        assert all(c >= 10 for c in chosen)


def test_nan_cost_counts_as_infeasible() -> None:
    result = opt_result([float("nan"), 1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0])
    assert candidates(result, execution_pool(result)) == [1]


@pytest.mark.parametrize("num_feasible, pool_size", [(1, 1), (3, 1), (4, 1), (5, 2), (7, 2), (8, 2), (9, 3), (20, 5), (21, 6)])
def test_pool_is_the_lowest_cost_quartile_rounded_up(num_feasible: int, pool_size: int) -> None:
    costs = [float(10 - i) for i in range(num_feasible)] + [0.0] * 3  # cheapest feasible last
    violations = [0.0] * num_feasible + [1.0] * 3
    result = opt_result(costs, violations, sort=False)
    pool = candidates(result, execution_pool(result))
    assert pool == list(range(num_feasible - 1, num_feasible - 1 - pool_size, -1))


def test_pool_keeps_ties_at_the_boundary_and_ignores_population_order() -> None:
    costs = [3.0, 1.0, 2.0, 1.0, 4.0, 5.0, 6.0, 7.0]  # quartile of 8 = 2 candidates; cost 1 twice
    assert candidates(opt_result(costs, [0.0] * 8), execution_pool(opt_result(costs, [0.0] * 8))) == [1, 3]
    costs = [1.0, 2.0, 2.0, 2.0, 5.0, 6.0, 7.0, 8.0]  # the 2nd cheapest ties with two more
    result = opt_result(costs, [0.0] * 8, sort=False)
    assert candidates(result, execution_pool(result)) == [0, 1, 2, 3]
    assert candidates(result, execution_pool(result, quantile=1.0)) == list(range(8))


def test_selection_is_deterministic_per_seed_and_uniform_over_the_pool() -> None:
    result = opt_result([float(i) for i in range(16)], [0.0] * 16)  # pool: candidates 0..3
    first = select_for_execution(result, seed=7)
    assert np.array_equal(first, select_for_execution(result, seed=7))
    assert np.array_equal(first, select_for_execution(result, seed=np.random.default_rng(7)))
    draws = [tuple(candidates(result, select_for_execution(result, seed=s))) for s in range(2000)]
    assert len(set(draws)) > 1
    counts = np.bincount([c for d in draws for c in d], minlength=4)
    assert counts.sum() == 6000 and set(np.flatnonzero(counts)) <= {0, 1, 2, 3}
    # each of the 4 is chosen with probability 3/4: 1500 of 2000 draws, binomial sd ~ 19
    assert np.all(np.abs(counts[:4] - 1500) < 100), counts


def test_small_pool_is_used_whole_then_drawn_with_replacement() -> None:
    result = opt_result([1.0, 2.0, 9.0, 9.5, 9.7, 9.9, 30.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # pool of 2
    for seed in range(50):
        chosen = candidates(result, select_for_execution(result, count=3, seed=seed))
        assert len(chosen) == 3 and set(chosen) == {0, 1}
    assert len(select_for_execution(result, count=1, seed=0)) == 1


def test_no_feasible_candidate_gives_an_empty_selection() -> None:
    result = opt_result([1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
    chosen = select_for_execution(result, seed=0)
    assert chosen.shape == (0,) and chosen.dtype == np.intp
    assert execution_pool(result).shape == (0,)


@pytest.mark.parametrize("kwargs", [{"count": 0}, {"quantile": 0.0}, {"quantile": 1.5}, {"seed": -1}])
def test_bad_selection_arguments(kwargs: dict) -> None:
    result = opt_result([1.0, 2.0], [0.0, 0.0])
    with pytest.raises(BadInputError):
        select_for_execution(result, **{"seed": 0, **kwargs})


# --- the evaluation world ------------------------------------------------------------------


def _on_table(name: str, shape, pose, **kw) -> ObjectSpec:
    return ObjectSpec(name=name, shape=shape, pose=pose, **kw)


def rich_scene() -> SceneSpec:
    """Free objects (one lying on its side), a fixture, a pot with a hinged lid, a fixed
    shelf with a hinged door, and beans in a pan."""
    side = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)  # 90 deg about x
    return SceneSpec(
        objects=(
            _on_table("block", BoxShape(type="box", size=(0.05, 0.05, 0.05)), (0.40, -0.20, 0.025, 1, 0, 0, 0), mass_kg=0.2),
            _on_table("can", CylinderShape(type="cylinder", radius=0.03, height=0.1), (0.35, 0.25, 0.03, *side), friction=0.6),
            _on_table("post", BoxShape(type="box", size=(0.04, 0.04, 0.2)), (0.80, -0.30, 0.1, 1, 0, 0, 0), fixed=True),
            _on_table("pot", BoxShape(type="box", size=(0.1, 0.1, 0.08)), (0.60, 0.25, 0.04, 1, 0, 0, 0), mass_kg=0.5),
            _on_table("lid", BoxShape(type="box", size=(0.1, 0.1, 0.01)), (0.60, 0.25, 0.085, 1, 0, 0, 0),
                      attached=HingeSpec(parent="pot", axis=(0, 1, 0), anchor=(-0.05, 0.0, 0.04))),
            _on_table("shelf", BoxShape(type="box", size=(0.1, 0.2, 0.1)), (0.85, 0.25, 0.05, 1, 0, 0, 0), fixed=True),
            _on_table("door", BoxShape(type="box", size=(0.01, 0.2, 0.1)), (0.795, 0.25, 0.05, 1, 0, 0, 0),
                      attached=HingeSpec(parent="shelf", axis=(0, 0, 1), anchor=(-0.05, -0.1, 0.0))),
            _on_table("pan", PanShape(type="pan", radius=0.09, wall_height=0.05), (0.45, 0.0, 0.025, 1, 0, 0, 0), mass_kg=0.8),
        ),
        particles=(ParticleGroup(name="bean", count=6, radius=0.008, inside="pan"),),
    )


def _yaw(q: np.ndarray) -> float:
    R = quat_to_matrix(q)
    return math.atan2(R[1, 0], R[0, 0])


def test_perturbation_is_deterministic_per_seed() -> None:
    scene = rich_scene()
    a, b = perturb_scene(scene, 3), perturb_scene(scene, 3)
    assert a.model_dump() == b.model_dump()
    assert a.model_dump() == perturb_scene(scene, np.random.default_rng(3)).model_dump()
    assert a.model_dump() != perturb_scene(scene, 4).model_dump()
    assert a.model_dump() != scene.model_dump()
    assert draw_perturbation(scene, 3).to_dict() == draw_perturbation(scene, 3).to_dict()
    json.dumps(draw_perturbation(scene, 3).to_dict())


def test_fixtures_untouched_heights_and_tilt_kept_names_and_order_kept() -> None:
    scene = rich_scene()
    for seed in range(20):
        world = perturb_scene(scene, seed)
        assert world.object_names() == scene.object_names()
        assert world.robot == scene.robot and world.cameras == scene.cameras
        assert world.table.size == scene.table.size and world.table.height == scene.table.height
        for before, after in zip(scene.objects, world.objects):
            if before.fixed:
                assert after == before
            assert after.pose[2] == before.pose[2], before.name
            # the object's own z axis keeps its angle to the vertical: only turns about W's z
            z_before = quat_to_matrix(np.asarray(before.pose[3:]))[:, 2]
            z_after = quat_to_matrix(np.asarray(after.pose[3:]))[:, 2]
            assert abs(z_before[2] - z_after[2]) < 1e-12, before.name
            assert after.fixed == before.fixed and after.shape == before.shape and after.attached == before.attached


def test_hinged_parts_move_with_their_parent_and_particles_with_their_container() -> None:
    scene = rich_scene()
    world = perturb_scene(scene, 11)
    pose = {o.name: np.asarray(o.pose) for o in scene.objects}
    moved = {o.name: np.asarray(o.pose) for o in world.objects}
    for child, parent in (("lid", "pot"), ("door", "shelf"), ("bean_0", "pan"), ("bean_5", "pan")):
        rel_before = compose_poses(invert_pose(pose[parent]), pose[child])
        rel_after = compose_poses(invert_pose(moved[parent]), moved[child])
        # spheres keep their position in the container's frame (a sphere's rotation is moot)
        same = slice(0, 3) if child.startswith("bean") else slice(0, 7)
        np.testing.assert_allclose(rel_after[same], rel_before[same], atol=1e-9)
    assert np.allclose(moved["door"], pose["door"])  # the shelf is a fixture
    assert not np.allclose(moved["lid"][:2], pose["lid"][:2])
    assert not np.allclose(moved["bean_0"][:2], pose["bean_0"][:2])


def test_particle_factors_apply_to_the_group_and_its_spheres() -> None:
    scene = rich_scene()
    world = perturb_scene(scene, 5)
    group = world.particle_group("bean")
    draw = draw_perturbation(scene, 5).particle_groups["bean"]
    assert group.mass_kg == pytest.approx(scene.particle_group("bean").mass_kg * draw.mass_scale)
    assert all(world.object(n).mass_kg == group.mass_kg and world.object(n).friction == group.friction for n in group.names())
    # the perturbed scene is what the scene format itself makes of it
    assert SceneSpec.model_validate(world.model_dump()).model_dump() == world.model_dump()


def test_noise_magnitudes_match_the_settings() -> None:
    scene = rich_scene()
    settings = DEFAULT_EVALUATION_WORLD
    n = 600
    dx, dy, dyaw, mass, friction, table = [], [], [], [], [], []
    block, can = scene.object("block"), scene.object("can")
    for seed in range(n):
        world = perturb_scene(scene, seed, settings)
        b, c = world.object("block"), world.object("can")
        dx.append(b.pose[0] - block.pose[0])
        dy.append(b.pose[1] - block.pose[1])
        dyaw.append(_yaw(np.asarray(b.pose[3:])) - _yaw(np.asarray(block.pose[3:])))
        mass.append(b.mass_kg / block.mass_kg)
        friction.append(c.friction / can.friction)
        table.append(world.table.friction / scene.table.friction)
    dx, dy, dyaw = np.array(dx), np.array(dy), np.array(dyaw)
    for values, std in ((dx, settings.position_std_m), (dy, settings.position_std_m), (dyaw, settings.yaw_std_rad)):
        assert abs(values.mean()) < 4 * std / math.sqrt(n)
        assert 0.9 * std < values.std() < 1.1 * std
        assert np.max(np.abs(values)) <= settings.clip_sigmas * std + 1e-12
    assert abs(np.corrcoef(dx, dy)[0, 1]) < 0.15
    for values, (low, high) in ((np.array(mass), settings.mass_scale_range), (np.array(friction), settings.friction_scale_range),
                                (np.array(table), settings.table_friction_scale_range)):
        assert low <= values.min() and values.max() <= high
        assert abs(values.mean() - 0.5 * (low + high)) < 0.02
        assert values.std() == pytest.approx((high - low) / math.sqrt(12), rel=0.1)


def test_settings_scale_the_noise_and_zero_noise_is_the_identity() -> None:
    scene = tiny_scene()
    still = EvaluationWorldSettings(position_std_m=0.0, yaw_std_rad=0.0, mass_scale_range=(1.0, 1.0),
                                    friction_scale_range=(1.0, 1.0), table_friction_scale_range=(1.0, 1.0))
    world = perturb_scene(scene, 0, still)
    for before, after in zip(scene.objects, world.objects):
        np.testing.assert_allclose(after.pose, before.pose, atol=1e-15)
        assert after.mass_kg == before.mass_kg and after.friction == before.friction
    big = EvaluationWorldSettings(position_std_m=0.05)
    shift = [perturb_scene(scene, s, big).object("block").pose[0] - scene.object("block").pose[0] for s in range(200)]
    assert 0.04 < np.std(shift) < 0.06


def test_perturbed_small_scene_still_passes_the_scene_checks() -> None:
    for seed in range(10):
        check_scene(perturb_scene(tiny_scene(), seed))


@pytest.mark.parametrize("bad", [{"mass_scale_range": (1.2, 0.8)}, {"friction_scale_range": (0.0, 1.0)},
                                 {"position_std_m": -0.001}, {"clip_sigmas": 0.0}, {"unknown": 1}])
def test_bad_settings_are_rejected(bad: dict) -> None:
    with pytest.raises(ValueError):
        EvaluationWorldSettings(**bad)


def test_every_setting_is_described_with_a_unit_or_range() -> None:
    for name, f in EvaluationWorldSettings.model_fields.items():
        assert f.description and ("(m" in f.description or "(rad" in f.description or "[low, high]" in f.description
                                  or "standard deviations" in f.description), name


# --- statistics ----------------------------------------------------------------------------


def test_standard_error_on_hand_values() -> None:
    assert standard_error([1.0, 0.0, 1.0, 1.0]) == pytest.approx(0.25)  # sample std 0.5 over sqrt(4)
    assert standard_error([0.7]) == 0.0
    assert standard_error([0.5, 0.5, 0.5]) == 0.0
    assert standard_error([0.0, 1.0]) == pytest.approx(math.sqrt(0.5) / math.sqrt(2))
    with pytest.raises(BadInputError):
        standard_error([])


def test_summary_of_runs_with_executions_and_failures() -> None:
    T, F = RunOutcome(True), RunOutcome(False, "block fell off")
    none = RunOutcome(None, "no feasible candidate")
    runs = [[T, T, F], [F, F, F], none, [T, T, T]]
    summary = summarize(runs, task="banana_in_pan")
    assert summary.run_scores == pytest.approx((2 / 3, 0.0, 0.0, 1.0))
    assert summary.mean == pytest.approx(5 / 12)
    assert summary.standard_error == pytest.approx(0.25)  # deviations .25, -.4167, -.4167, .5833: sum sq .75
    assert summary.num_runs == 4 and summary.num_executions == 9 and summary.num_without_trajectory == 1
    data = json.loads(json.dumps(summary.to_dict()))
    assert data["task"] == "banana_in_pan" and data["mean"] == pytest.approx(5 / 12) and data["num_runs"] == 4


def test_a_run_without_executions_is_a_failure() -> None:
    assert run_score([]) == 0.0
    assert run_score(RunOutcome(None)) == 0.0
    assert run_score(RunOutcome(True)) == 1.0
    summary = summarize([[], RunOutcome(True)])
    assert summary.run_scores == (0.0, 1.0) and summary.num_without_trajectory == 1
    assert summarize([RunOutcome(True)]).standard_error == 0.0


def test_aggregate_over_tasks() -> None:
    T, F = RunOutcome(True), RunOutcome(False)
    a = summarize([T, F], task="a")
    b = summarize([T, T, T, F], task="b")
    total = summarize_tasks([a, b])
    assert total.mean == pytest.approx(4 / 6)
    assert total.mean_of_task_means == pytest.approx(0.625)
    assert total.standard_error == pytest.approx(math.sqrt(4 / 15) / math.sqrt(6))
    assert total.num_runs == 6
    data = json.loads(json.dumps(total.to_dict()))
    assert [t["task"] for t in data["tasks"]] == ["a", "b"] and data["num_tasks"] == 2


def test_bad_outcomes_and_empty_inputs() -> None:
    with pytest.raises(BadInputError):
        RunOutcome("yes")  # type: ignore[arg-type]
    with pytest.raises(BadInputError):
        summarize([])
    with pytest.raises(BadInputError):
        summarize([[True]])  # type: ignore[list-item]
    with pytest.raises(BadInputError):
        summarize_tasks([])
    assert RunOutcome(np.bool_(True)).success is True


def test_the_page_shows_the_default_settings() -> None:
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "evaluation.md").read_text(encoding="utf-8")
    for name, value in DEFAULT_EVALUATION_WORLD.model_dump().items():
        shown = f"[{value[0]:g}, {value[1]:g}]" if isinstance(value, tuple) else f"{value:.3g}"
        assert f"| `{name}` | {shown}" in text, (name, shown)
