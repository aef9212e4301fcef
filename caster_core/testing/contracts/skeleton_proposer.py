"""Checks for SkeletonProposers, on a small two-mug problem built in code: skills
``pick[mug_a]``, ``pick[mug_b]``, ``place[MUG,PEG]`` for both mugs on ``peg_1`` and ``peg_2``,
and ``open[door,cabinet]``, which touches no goal object; goal ``hang(mug_a, peg_1) &
hang(mug_b, ?)``. The problem carries its symbolic description (:data:`SYMBOLS`: both mugs
on the table, the door closed) for proposers that plan symbolically."""

from __future__ import annotations

from caster_core.planning import PlanningProblem, Skeleton, SkillCall, SymbolicDomain, achieves, format_skeleton, starts_with
from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, expect_clear_error, require

SKILL_KEYS = ("pick[mug_a]", "pick[mug_b]", "place[mug_a,peg_1]", "place[mug_a,peg_2]", "place[mug_b,peg_1]",
              "place[mug_b,peg_2]", "open[door,cabinet]")
ENTITIES = {"mug_a": "a red mug", "mug_b": "a blue mug", "peg_1": "the left peg", "peg_2": "the right peg",
            "door": "the cabinet's door", "cabinet": "a wooden cabinet"}
GOAL = "hang(mug_a, peg_1) & hang(mug_b, ?)"
LIMIT = 6
SYMBOLS = SymbolicDomain(
    pddl="""(define (domain two_mugs)
  (:requirements :strips :typing)
  (:types mug peg door cabinet)
  (:predicates (handempty) (holding ?m - mug) (ontable ?m - mug) (free ?p - peg) (hang ?m - mug ?p - peg) (hang-any ?m - mug)
               (closed ?d - door) (opened ?c - cabinet)
               (can-pick ?m - mug) (can-place ?m - mug ?p - peg) (can-open ?d - door ?c - cabinet))
  (:action pick :parameters (?m - mug) :precondition (and (handempty) (ontable ?m) (can-pick ?m))
    :effect (and (holding ?m) (not (handempty)) (not (ontable ?m))))
  (:action place :parameters (?m - mug ?p - peg) :precondition (and (holding ?m) (free ?p) (can-place ?m ?p))
    :effect (and (hang ?m ?p) (hang-any ?m) (handempty) (not (holding ?m)) (not (free ?p))))
  (:action open :parameters (?d - door ?c - cabinet) :precondition (and (handempty) (closed ?d) (can-open ?d ?c))
    :effect (and (opened ?c) (not (closed ?d)))))
""",
    objects={"mug_a": "mug", "mug_b": "mug", "peg_1": "peg", "peg_2": "peg", "door": "door", "cabinet": "cabinet"},
    facts=("(handempty)", "(ontable mug_a)", "(ontable mug_b)", "(free peg_1)", "(free peg_2)", "(closed door)"),
)


def problem(goal: str = GOAL) -> PlanningProblem:
    return PlanningProblem.of(goal, SKILL_KEYS, ENTITIES, SYMBOLS)


def _well_formed(what: str, out: object, case: PlanningProblem, limit: int) -> tuple[Skeleton, ...]:
    require(isinstance(out, tuple), f"{what}: propose returned a {type(out).__name__}, not a tuple")
    assert isinstance(out, tuple)
    require(len(out) <= limit, f"{what}: {len(out)} skeletons for limit {limit}")
    offered = set(case.skills)
    for k, skeleton in enumerate(out):
        require(isinstance(skeleton, tuple) and all(isinstance(c, SkillCall) for c in skeleton),
                f"{what}: skeleton {k} is not a tuple of SkillCalls: {skeleton!r}")
        strange = [c.key for c in skeleton if c not in offered]
        require(not strange, f"{what}: skeleton {k} ({format_skeleton(skeleton)}) calls {strange}, which the library does not offer")
        for atom in case.atoms:
            require(any(achieves(c, atom) for c in skeleton),
                    f"{what}: skeleton {k} ({format_skeleton(skeleton)}) has no call that achieves {atom}")
    names = [format_skeleton(s) for s in out]
    require(len(set(names)) == len(names), f"{what}: a skeleton comes twice: {names}")
    return out


@contract(Kind.SKELETON_PROPOSER)
def skeletons_well_formed(ctx: CheckContext) -> None:
    """propose returns a tuple of at most limit distinct skeletons, each a tuple of the
    library's SkillCalls with a call achieving every goal atom; at least one for a goal the
    library can achieve."""
    proposer = ctx.build()
    for limit in (1, LIMIT):
        out = _well_formed(f"limit {limit}", proposer.propose(problem(), (), limit), problem(), limit)
        require(out, f"limit {limit}: no skeleton for {GOAL}, which the library achieves (pick then place per mug)")


@contract(Kind.SKELETON_PROPOSER)
def failed_prefixes_pruned(ctx: CheckContext) -> None:
    """No skeleton starts with a failed prefix: after the first skeleton's first call fails,
    and after a whole skeleton fails, the proposer offers others that avoid them."""
    proposer = ctx.build()
    first = proposer.propose(problem(), (), LIMIT)
    require(first, f"no skeleton for {GOAL}")
    for failed in ((first[0][:1],), (first[0],), (first[0][:1], first[-1])):
        out = _well_formed(f"failed {[format_skeleton(f) for f in failed]}", proposer.propose(problem(), failed, LIMIT), problem(), LIMIT)
        bad = [format_skeleton(s) for s in out if any(starts_with(s, f) for f in failed)]
        require(not bad, f"failed prefixes {[format_skeleton(f) for f in failed]}: still proposed {bad}")
        require(out, f"failed prefixes {[format_skeleton(f) for f in failed]}: nothing else proposed, though other orders and pegs remain")


@contract(Kind.SKELETON_PROPOSER)
def deterministic(ctx: CheckContext) -> None:
    """The same problem and failed prefixes give the same skeletons twice, and from a fresh instance."""
    a, b = ctx.build(), ctx.build()
    failed = (tuple(SkillCall.parse(k) for k in ("pick[mug_b]",)),)
    for prefixes in ((), failed):
        once = a.propose(problem(), prefixes, LIMIT)
        for other, label in ((a.propose(problem(), prefixes, LIMIT), "two calls"), (b.propose(problem(), prefixes, LIMIT), "a fresh instance")):
            require(other == once, f"{label} gave different skeletons: {[format_skeleton(s) for s in once]} vs "
                                   f"{[format_skeleton(s) for s in other]}")


@contract(Kind.SKELETON_PROPOSER)
def open_targets_are_the_planners(ctx: CheckContext) -> None:
    """A ``?`` target admits every anchor the library can put the object on (both pegs come
    up once one has failed); a goal the library cannot achieve gives no skeleton."""
    proposer = ctx.build()
    case = problem("hang(mug_b, ?)")
    out = _well_formed("hang(mug_b, ?)", proposer.propose(case, (), LIMIT), case, LIMIT)
    require(out, "hang(mug_b, ?): no skeleton, though place[mug_b,peg_1] and place[mug_b,peg_2] exist")
    pegs = {c.anchor for s in out for c in s if c.name == "place"}
    if pegs != {"peg_1", "peg_2"}:
        used = next(iter(pegs)) if pegs else None
        failed = tuple(s for s in out if any(c.anchor == used for c in s))
        again = proposer.propose(case, failed, LIMIT)
        pegs |= {c.anchor for s in again for c in s if c.name == "place"}
    require(pegs == {"peg_1", "peg_2"}, f"hang(mug_b, ?): only {sorted(pegs)} proposed, never the other peg")
    nothing = problem("hang(mug_a, cabinet)")
    out = proposer.propose(nothing, (), LIMIT)
    require(out == (), f"hang(mug_a, cabinet): no skill puts mug_a on the cabinet, yet {[format_skeleton(s) for s in out]} proposed")


@contract(Kind.SKELETON_PROPOSER)
def bad_limit_is_clear_error(ctx: CheckContext) -> None:
    """limit 0 raises a caster error (or ValueError) that names the limit."""
    proposer = ctx.build()
    expect_clear_error(lambda: proposer.propose(problem(), (), 0), "limit 0", "limit")
