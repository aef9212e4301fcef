"""Checks for Planners, in the block world of :mod:`caster_core.testing.fakes.planner` (the
real Panda's kinematics, scripted skills, the honest fake proposer and transit planner): goal
``put(block, ?)``, where placing on ``pad_a`` puts the block into a crate and ``pad_b`` is free;
``put(block, pad_far)`` is out of reach."""

from __future__ import annotations

import numpy as np

from caster_core.kinematics import RobotKinematics
from caster_core.planning import achieves, format_skeleton
from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require
from caster_core.testing.fakes.planner import block_problem, fake_block_world
from caster_core.testing.fakes.planning import FakeSkeletonProposer
from caster_core.testing.fakes.transit import FakeTransitPlanner

OPEN_GOAL = "put(block, ?)"
UNREACHABLE_GOAL = "put(block, pad_far)"


def _plan(planner: object, goal: str, seed: int = 0):  # noqa: ANN202 - a Plan
    scene, library = fake_block_world()
    return planner.plan(block_problem(goal), scene, library, FakeSkeletonProposer(), FakeTransitPlanner(), seed)  # type: ignore[attr-defined]


@contract(Kind.PLANNER)
def plan_is_executable(ctx: CheckContext) -> None:
    """For a reachable goal: steps that are the problem's calls in a proposed skeleton, every
    goal atom achieved, each step's learned key its grounding, joint paths within the limits,
    times from 0 increasing."""
    plan = _plan(ctx.build(), OPEN_GOAL)
    require(plan.found and plan.steps, f"{OPEN_GOAL}: no plan ({plan.reason}), though pick then place on pad_b works")
    problem = block_problem(OPEN_GOAL)
    _, library = fake_block_world()
    calls = tuple(step.call for step in plan.steps)
    strange = [c.key for c in calls if c not in problem.skills]
    require(not strange, f"the plan calls {strange}, which the problem does not offer")
    require(any(r.get("outcome") == "found" and r.get("skeleton") == format_skeleton(calls) for r in plan.skeletons),
            f"the plan {format_skeleton(calls)} is not a skeleton recorded as found: {[dict(r) for r in plan.skeletons]}")
    for atom in problem.atoms:
        require(any(achieves(c, atom) for c in calls), f"the plan {format_skeleton(calls)} does not achieve {atom}")
    kinematics = RobotKinematics.load("panda")
    for step in plan.steps:
        require(step.learned == library.grounding[step.call], f"{step.call.key} runs {step.learned}, not {library.grounding[step.call]}")
        q = np.asarray(step.q)
        require(q.ndim == 2 and q.shape[1] == kinematics.num_joints and len(step.times_s) == len(q) == len(step.grip),
                f"{step.call.key}: q {q.shape}, times {np.shape(step.times_s)}, grip {np.shape(step.grip)} do not line up")
        require(np.all(q >= kinematics.lower - 1e-6) and np.all(q <= kinematics.upper + 1e-6), f"{step.call.key}: q leaves the joint limits")
        require(step.times_s[0] > 0 and np.all(np.diff(step.times_s) > 0), f"{step.call.key}: times do not increase from the start")


@contract(Kind.PLANNER, requires=("effect_checks",))
def predicted_collision_avoided(ctx: CheckContext) -> None:
    """(Planners that check predicted effects.) The plan places the block on the free pad,
    and the tree records the predicted collision with the crate that ruled out the other."""
    plan = _plan(ctx.build(), OPEN_GOAL)
    require(plan.found, f"{OPEN_GOAL}: no plan ({plan.reason})")
    last = plan.steps[-1].call.key
    require(last == "place[block,pad_b]", f"the plan ends with {last}; on pad_a the predicted block lands in the crate")
    require(any(n.status == "collision" for n in plan.tree), "no node of the tree records the predicted collision on pad_a")


@contract(Kind.PLANNER)
def unreachable_goal_has_no_plan(ctx: CheckContext) -> None:
    """Out of reach: no steps, a reason in words, and the rejections in the tree."""
    plan = _plan(ctx.build(), UNREACHABLE_GOAL)
    require(not plan.found and not plan.steps, f"{UNREACHABLE_GOAL}: a plan of {len(plan.steps)} steps for a pad beyond the arm's reach")
    require(isinstance(plan.reason, str) and plan.reason.strip(), "no reason given for finding no plan")
    require(any(n.status == "kinematics" for n in plan.tree), "the tree records no rejected sample")


@contract(Kind.PLANNER)
def deterministic(ctx: CheckContext) -> None:
    """The same arguments give the same plan twice, and from a fresh instance (joint paths
    byte for byte)."""
    planner = ctx.build()
    first = _plan(planner, OPEN_GOAL, seed=3)
    for other, label in ((_plan(planner, OPEN_GOAL, seed=3), "a second call"), (_plan(ctx.build(), OPEN_GOAL, seed=3), "a fresh instance")):
        same = ([s.call for s in other.steps] == [s.call for s in first.steps] and len(other.steps) == len(first.steps)
                and all(np.array_equal(a.q, b.q) and np.array_equal(a.times_s, b.times_s) for a, b in zip(other.steps, first.steps)))
        require(same, f"{label} gave another plan: {[s.call.key for s in other.steps]} vs {[s.call.key for s in first.steps]}")


@contract(Kind.PLANNER)
def solution_is_a_tree_path(ctx: CheckContext) -> None:
    """``solution`` runs from the tree's root down parent by parent to a ``goal`` node, one
    node per step."""
    plan = _plan(ctx.build(), OPEN_GOAL)
    require(plan.found, f"{OPEN_GOAL}: no plan ({plan.reason})")
    nodes = {n.id: n for n in plan.tree}
    path = list(plan.solution)
    require(len(path) == len(plan.steps) + 1, f"solution has {len(path)} nodes for {len(plan.steps)} steps (root + one per step)")
    require(all(i in nodes for i in path), f"solution names nodes the tree lacks: {[i for i in path if i not in nodes]}")
    require(nodes[path[0]].parent is None, "the solution does not start at the root")
    for parent, child in zip(path, path[1:]):
        require(nodes[child].parent == parent, f"solution node {child}'s parent is {nodes[child].parent}, not {parent}")
    require(nodes[path[-1]].status == "goal", f"the solution's last node is {nodes[path[-1]].status!r}, not 'goal'")
