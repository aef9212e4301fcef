import math

import numpy as np
import pytest

from caster_core.errors import BadInputError, UnknownPluginError
from caster_core.kinematics import IKResult, RobotKinematics
from caster_core.protocols import Problem
from caster_core.specs import ConstraintsSpec
from caster_core.testing.fakes.features import FakeFeatureExtractor, FakeFeatureExtractorConfig
from caster_core.testing.fakes.optimizers import FakeRandomSearch, FakeRandomSearchConfig
from caster_core.testing.fakes.simulator import FakeSimulator, FakeSimulatorConfig
from caster_core.testing.fixtures import tiny_task
from caster_core.trajectory import TOP_DOWN_ROTVEC, GripperSchedule, TrajectoryParameterization, fit_spline
from caster_core.twin_problem import (
    FORCE_COLUMN,
    IK_POSITION_COLUMN,
    JOINT_LIMIT_COLUMN,
    UNSTABLE_COLUMN,
    UNSTABLE_COST,
    TwinProblem,
    weighted_feature_cost,
)
from caster_core.types import FeatureReference, ObjectTrack, Relation, RolloutBatch

FPS = 24.0
NAMES = ("block", "bowl", "mug")


class PointKinematics:
    """Kinematics of the fake twin, whose three joints are the TCP position in W (the base
    frame): IK clips the target position into the joint box; rotations are ignored."""

    def __init__(self, config: FakeSimulatorConfig) -> None:
        self.lower = np.asarray(config.joint_lower, float)
        self.upper = np.asarray(config.joint_upper, float)
        self.home = np.asarray(config.home, float)
        self.num_joints = 3

    def solve_ik_batch(self, X_BT, q_start, **options) -> IKResult:
        p = np.asarray(X_BT, float)[..., :3]
        q = np.clip(p, self.lower, self.upper)
        error = np.linalg.norm(p - q, axis=-1)
        return IKResult(q=q, success=error <= 1e-4, position_error_m=error, rotation_error_rad=np.zeros(error.shape),
                        iterations=np.zeros(error.shape, np.int64))


class ScriptedSimulator:
    """A simulator that answers every rollout with a hand-made batch (rows in order) and
    checks that it is only given what a Simulator's contract allows."""

    object_names = NAMES
    num_joints = 3

    def __init__(self, batch: RolloutBatch, lower, upper) -> None:
        self.batch = batch
        self.lower, self.upper = np.asarray(lower), np.asarray(upper)
        self.calls: list[int] = []
        self.restores = 0
        self.offset = 0

    def snapshot(self) -> bytes:
        return b"state"

    def restore(self, state: bytes) -> None:
        assert state == b"state"
        self.restores += 1

    def rollout(self, joint_targets, gripper_targets, fps) -> RolloutBatch:
        q, g = np.asarray(joint_targets), np.asarray(gripper_targets)
        assert q.ndim == 3 and q.shape[2] == 3 and g.shape == q.shape[:2]
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(g))
        assert np.all(q >= self.lower) and np.all(q <= self.upper)
        assert np.all((g >= 0) & (g <= 1))
        assert fps == FPS
        B = q.shape[0]
        rows = slice(self.offset, self.offset + B)
        self.offset += B
        self.calls.append(B)
        b = self.batch
        return RolloutBatch(object_names=b.object_names, object_poses=b.object_poses[rows], ee_poses=b.ee_poses[rows],
                            joint_positions=b.joint_positions[rows], peak_contact_force_n=b.peak_contact_force_n[rows],
                            joint_limit_margin=b.joint_limit_margin[rows], unstable=b.unstable[rows])


def parameterization(num_frames: int, P: int = 6) -> TrajectoryParameterization:
    table = tiny_task().scene.table
    return TrajectoryParameterization.over_table(P, table_center_xy=table.center, table_size_xy=table.size,
                                                 table_height_m=table.height, num_frames=num_frames, fps=FPS)


def test_weighted_feature_cost_of_hand_made_features():
    reference = FeatureReference(reference=np.zeros((3, 2)), weights=np.array([1.0, 0.0, 3.0]), relations=(Relation("a"),))
    features = np.array([
        [[3.0, 4.0], [100.0, 0.0], [0.0, 0.0]],  # 5 at weight 1, ignored, 0 at weight 3
        [[0.0, 0.0], [0.0, 0.0], [0.6, 0.8]],  # 1 at weight 3
        [[np.nan, 0.0], [0.0, 0.0], [0.0, 0.0]],
    ])
    cost = weighted_feature_cost(features, reference)
    np.testing.assert_allclose(cost[:2], [5.0 / 4.0, 3.0 / 4.0])
    assert math.isnan(cost[2])
    with pytest.raises(BadInputError, match="like the reference"):
        weighted_feature_cost(np.zeros((1, 3, 3)), reference)
    with pytest.raises(BadInputError, match="sum to 0"):
        weighted_feature_cost(np.zeros((1, 3, 2)), FeatureReference(np.zeros((3, 2)), np.zeros(3), (Relation("a"),)))


# --- violation columns on a hand-made rollout ------------------------------------------------


T_SMALL = 25
OFFSETS = [(0.0, 0.0, 0.0), (0.03, 0.0, 0.04), (0.05, 0.0, 0.0)]  # block off its reference by these


def scripted_case(joint_limits: bool = True, max_batch: int | None = None):
    """A problem over a scripted twin whose 4 rows are: on the reference; 5 cm off, 32 N on the
    mug and 0.02 rad past a joint limit; off by 5 cm in the second half only, 20 N on the mug
    (the limit itself) and a candidate out of the IK's reach; unstable."""
    task = tiny_task()
    if not joint_limits:
        task = task.model_copy(update={"constraints": ConstraintsSpec(joint_limits=False)})
    T = T_SMALL
    relative = np.array([0.0, 0.0, 0.045])
    weights = np.where(np.arange(T) < T // 2, 1.0, 3.0)
    reference = FeatureReference(np.tile(relative, (T, 1)), weights, (Relation("block", "bowl", ("x", "y", "z")),))
    bowl = np.array([0.5, 0.15, 0.02])
    poses = np.zeros((4, T, 3, 7))
    poses[..., 3] = 1.0
    poses[:, :, 1, :3] = bowl
    poses[:, :, 2, :3] = [0.65, 0.0, 0.05]
    for b, offset in enumerate(OFFSETS):
        poses[b, :, 0, :3] = bowl + relative + np.asarray(offset)
    poses[2, : T // 2, 0, :3] = bowl + relative  # row 2 is on the reference in the first half
    poses[3] = np.nan
    batch = RolloutBatch(
        object_names=NAMES, object_poses=poses, ee_poses=np.zeros((4, T, 7)), joint_positions=np.zeros((4, T, 3)),
        peak_contact_force_n=np.array([[1.0, 2.0, 5.0], [1.0, 2.0, 32.0], [1.0, 2.0, 20.0], [np.nan] * 3]),
        joint_limit_margin=np.array([0.3, -0.02, 0.0, np.nan]), unstable=np.array([False, False, False, True]),
    )
    config = FakeSimulatorConfig()
    kin = PointKinematics(config)
    sim = ScriptedSimulator(batch, config.joint_lower, config.joint_upper)
    param = parameterization(T)
    problem = TwinProblem(parameterization=param, kinematics=kin, simulator=sim,
                          feature_extractor=FakeFeatureExtractor(FakeFeatureExtractorConfig()), reference=reference, task=task,
                          max_batch=max_batch)
    centre = 0.5 * (param.bounds.lower + param.bounds.upper)
    candidates = np.tile(centre, (4, 1))
    candidates[2, 0:6 * param.num_control_points:6] = 1.05  # every control x beyond the joint box (x <= 1.0)
    return problem, sim, candidates, weights


def test_violation_columns_and_costs_of_a_hand_made_rollout():
    problem, sim, candidates, weights = scripted_case()
    assert isinstance(problem, Problem)
    assert problem.constraint_names == (FORCE_COLUMN, JOINT_LIMIT_COLUMN, IK_POSITION_COLUMN, "ik_rotation_rad", UNSTABLE_COLUMN)
    assert problem.monitored_objects == ("mug",)
    detailed = problem.evaluate_detailed(candidates)
    ev = detailed.evaluation
    late = weights[T_SMALL // 2:].sum()
    np.testing.assert_allclose(ev.costs, [0.0, 0.05, 0.05 * late / weights.sum(), UNSTABLE_COST], atol=1e-12)
    expected = np.array([
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [12.0, 0.02, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.05 - 0.005, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1.0],
    ])
    np.testing.assert_allclose(ev.violations, expected, atol=1e-9)
    np.testing.assert_array_equal(ev.feasible, [True, False, False, False])
    assert np.all(np.isfinite(ev.costs))
    np.testing.assert_allclose(detailed.violation(FORCE_COLUMN), expected[:, 0])
    assert math.isnan(detailed.feature_cost[3]) and np.all(np.isnan(detailed.features[3]))
    assert detailed.plan.joint_targets.shape == (4, T_SMALL, 3)
    assert sim.calls == [4] and sim.restores == 1


def test_joint_limit_column_only_when_the_task_asks():
    problem, _, candidates, _ = scripted_case(joint_limits=False)
    assert JOINT_LIMIT_COLUMN not in problem.constraint_names
    ev = problem.evaluate(candidates)
    assert ev.violations.shape == (4, 4)
    np.testing.assert_allclose(ev.violations[1], [12.0, 0.0, 0.0, 0.0])


def test_non_finite_candidates_never_reach_the_simulator():
    problem, sim, candidates, _ = scripted_case()
    candidates = candidates[:3].copy()
    candidates[1, 4] = np.nan
    ev = problem.evaluate(candidates)
    assert sim.calls == [2]
    assert ev.costs[1] == UNSTABLE_COST and ev.violations[1, -1] == 1.0 and not ev.feasible[1]
    with pytest.raises(ValueError, match=r"\(B, "):
        problem.evaluate(candidates[:, :5])


def test_batches_are_split_when_asked():
    problem, sim, candidates, _ = scripted_case()
    whole = problem.evaluate(candidates)
    problem, sim, candidates, _ = scripted_case(max_batch=3)
    split = problem.evaluate(candidates)
    assert sim.calls == [3, 1] and sim.restores == 2
    np.testing.assert_array_equal(split.costs, whole.costs)
    np.testing.assert_array_equal(split.violations, whole.violations)


def test_fixed_irrelevant_objects_are_not_monitored():
    task = tiny_task()
    objects = tuple(o.model_copy(update={"fixed": True}) if o.name == "mug" else o for o in task.scene.objects)
    task = task.model_copy(update={"scene": task.scene.model_copy(update={"objects": objects})})
    config = FakeSimulatorConfig()
    sim = FakeSimulator(config)
    sim.load(task.scene)
    assert "mug" not in sim.object_names
    reference = FeatureReference(np.zeros((T_SMALL, 3)), np.ones(T_SMALL), (Relation("block", "bowl"),))
    problem = TwinProblem(parameterization=parameterization(T_SMALL), kinematics=PointKinematics(config), simulator=sim,
                          feature_extractor=FakeFeatureExtractor(FakeFeatureExtractorConfig()), reference=reference, task=task)
    assert problem.monitored_objects == ()
    centre = 0.5 * (problem.bounds.lower + problem.bounds.upper)
    assert problem.evaluate(centre[None]).violations[0, 0] == 0.0


def test_mismatched_parts_are_refused():
    task = tiny_task()
    config = FakeSimulatorConfig()
    sim = FakeSimulator(config)
    sim.load(task.scene)
    reference = FeatureReference(np.zeros((T_SMALL, 3)), np.ones(T_SMALL), (Relation("block", "bowl"),))
    fe = FakeFeatureExtractor(FakeFeatureExtractorConfig())
    with pytest.raises(BadInputError, match="joints"):
        TwinProblem(parameterization=parameterization(T_SMALL), kinematics=RobotKinematics.load("panda"), simulator=sim,
                    feature_extractor=fe, reference=reference, task=task)
    with pytest.raises(BadInputError, match="time steps"):
        TwinProblem(parameterization=parameterization(T_SMALL + 1), kinematics=PointKinematics(config), simulator=sim,
                    feature_extractor=fe, reference=reference, task=task)


# --- the fake twin end to end ------------------------------------------------------------------


def block_path(T: int = 121, t0: float = 1.5, t1: float = 3.5):
    t = np.arange(T) / FPS
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    start, end = np.array([0.45, -0.10, 0.025]), np.array([0.50, 0.15, 0.065])
    p = start + s[:, None] * (end - start)
    p[:, 2] += 0.48 * s * (1 - s)
    return p


def fake_twin_case():
    task = tiny_task()
    config = FakeSimulatorConfig()
    sim = FakeSimulator(config)
    sim.load(task.scene)
    p = block_path()
    track = ObjectTrack(np.concatenate([p, np.tile([1.0, 0.0, 0.0, 0.0], (121, 1))], axis=1), np.ones(121, bool), np.ones(121))
    fe = FakeFeatureExtractor(FakeFeatureExtractorConfig())
    reference = fe.fit([{"block": track}], task)
    param = parameterization(121, P=16)
    problem = TwinProblem(parameterization=param, kinematics=PointKinematics(config), simulator=sim,
                          feature_extractor=fe, reference=reference, task=task)
    # The tool goes to the block in 1 s, waits, and carries it along its path.
    times = param.times_s
    tool = np.where((times < 1.5)[:, None], p[0], p)
    approach = np.clip(times / 1.0, 0.0, 1.0)[:, None]
    tool = np.where((times < 1.0)[:, None], np.asarray(config.home) + approach * (p[0] - np.asarray(config.home)), tool)
    down = np.tile(np.array([0.0, 1.0, 0.0, 0.0]), (121, 1))  # TOP_DOWN_ROTVEC as a quaternion
    spline = fit_spline(np.concatenate([tool, down], axis=1), times, param.num_control_points)
    good = param.bounds.clip(param.encode(spline, GripperSchedule(close_s=1.1, open_s=3.9)))
    never_closes = param.bounds.clip(param.encode(spline, GripperSchedule(close_s=math.inf)))
    return problem, sim, good, never_closes


def test_the_fake_twin_rewards_carrying_the_block_like_the_video():
    problem, sim, good, never_closes = fake_twin_case()
    before = sim.snapshot()
    detailed = problem.evaluate_detailed(np.stack([good, never_closes]))
    ev = detailed.evaluation
    assert ev.costs[0] < 0.01 < 0.1 < ev.costs[1]
    np.testing.assert_array_equal(ev.feasible, [True, True])
    block = detailed.rollout.object_names.index("block")
    np.testing.assert_allclose(detailed.rollout.object_poses[0, -1, block, :3], [0.50, 0.15, 0.065], atol=0.01)
    assert sim.snapshot() == before
    again = problem.evaluate(np.stack([good, never_closes]))
    np.testing.assert_array_equal(again.costs, ev.costs)
    assert TOP_DOWN_ROTVEC == (math.pi, 0.0, 0.0)


def test_an_optimizer_improves_a_poor_start_on_the_fake_twin():
    problem, _, good, _ = fake_twin_case()
    start = good.copy()
    start[-2] = 1.45  # closes late, the tool is still at the block: the grasp happens, a bit later
    start[2::6][:8] += 0.03  # part of the path 3 cm high
    optimizer = FakeRandomSearch(FakeRandomSearchConfig(population=8, iterations=4))
    result = optimizer.minimize(problem, problem.bounds.clip(start), seed=0)
    assert result.best_cost <= problem.evaluate(problem.bounds.clip(start)[None]).costs[0]
    assert result.best_violation == 0.0


# --- the real twin -------------------------------------------------------------------------------


def test_a_seed_from_the_block_video_picks_the_block_up_in_the_mujoco_twin():
    from caster_core.registry import Registry
    from caster_core.seeding import seed_from_tracks

    task = tiny_task()
    try:
        sim = Registry.discover().create("simulator", "mujoco", {})
    except UnknownPluginError:
        pytest.skip("the mujoco simulator plugin is not installed")
    sim.load(task.scene)
    p = block_path()
    track = ObjectTrack(np.concatenate([p, np.tile([1.0, 0.0, 0.0, 0.0], (121, 1))], axis=1), np.ones(121, bool), np.ones(121))
    fe = FakeFeatureExtractor(FakeFeatureExtractorConfig())
    reference = fe.fit([{"block": track}], task)
    kin = RobotKinematics.load("panda")
    seed = seed_from_tracks({"block": track}, task.scene, ["block"], parameterization(121, P=16), kin)
    param = seed.parameterization(16)
    problem = TwinProblem(parameterization=param, kinematics=kin, simulator=sim, feature_extractor=fe,
                          reference=reference, task=task)
    elsewhere = param.zero.copy()
    elsewhere[0:6 * 16:6] = param.position_range_m  # every control point 10 cm along x: the block is set down beside the bowl
    detailed = problem.evaluate_detailed(np.stack([param.zero, elsewhere]))
    ev = detailed.evaluation
    block = detailed.rollout.object_names.index("block")
    lifted = detailed.rollout.object_poses[0, :, block, 2].max()
    assert lifted > 0.12  # carried through the lift, not pushed
    np.testing.assert_allclose(detailed.rollout.object_poses[0, -1, block, :3], [0.50, 0.15, 0.065], atol=0.01)
    assert ev.feasible[0] and ev.costs[0] < 0.01
    assert ev.costs[1] > 0.03
