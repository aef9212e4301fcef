"""What planning with learned skills talks about: goals in words, skill calls, skeletons.

A **goal** is a conjunction of atoms ``verb(OBJECT, TARGET)`` joined by ``&``, for example
``hang(mug_short, peg_low_1) & hang(mug_tall, peg_high_1)``; a target written ``?`` is left to
the planner (``hang(mug_tall, ?)``: any peg a learned skill can put the mug on).

A **skill call** is one learned skill on its entities, anchor last: ``pick[mug_short]``,
``place[mug_short,peg_low_1]`` (the keys of :class:`caster_core.demos.SkillSegment` and of a
skill library's ``skills.json``). A **skeleton** is a sequence of skill calls that a planner
tries to instantiate with sampled trajectories, in order.

A :class:`PlanningProblem` is what a SkeletonProposer sees: the goal, the skill calls the
learned library offers, the scene's entities with their descriptions and, where the domain has
one, its :class:`SymbolicDomain` (hand-written PDDL operators and the facts that hold at the
start, for symbolic planners).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

from caster_core.errors import BadInputError

__all__ = ["GoalAtom", "PlanningProblem", "ReplanMode", "Skeleton", "SkillCall", "SymbolicDomain", "achieves", "format_skeleton", "goal_chains", "parse_goal", "starts_with"]

ANY = "?"
"""A goal atom's target left to the planner."""

ReplanMode = Literal["off", "hand_empty", "skill"]
"""How a plan runs (:mod:`caster_core.replanning`): open loop, or replanned every time the hand is
empty or after every skill."""

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_ATOM = re.compile(rf"\s*({_NAME})\(\s*({_NAME})\s*,\s*({_NAME}|\?)\s*\)\s*")
_CALL = re.compile(rf"\s*({_NAME})\[\s*({_NAME}(?:\s*,\s*{_NAME})*)\s*\]\s*")


@dataclass(frozen=True, order=True)
class SkillCall:
    """One learned skill on its entities (anchor last): ``SkillCall("place", ("mug", "peg"))``
    is ``place[mug,peg]``."""

    name: str
    entities: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "entities", tuple(self.entities))
        if not re.fullmatch(_NAME, self.name) or not self.entities or not all(re.fullmatch(_NAME, e) for e in self.entities):
            raise BadInputError(f"skill call {self.name}{list(self.entities)} is not NAME[ENTITY,...]", "e.g. place[mug_short,peg_low_1]")

    @property
    def key(self) -> str:
        return f"{self.name}[{','.join(self.entities)}]"

    @property
    def anchor(self) -> str:
        return self.entities[-1]

    @classmethod
    def parse(cls, key: str) -> SkillCall:
        """``"place[mug,peg]"`` -> ``SkillCall("place", ("mug", "peg"))``."""
        match = _CALL.fullmatch(key)
        if not match:
            raise BadInputError(f"skill key {key!r} is not NAME[ENTITY,...]", "e.g. pick[mug_short] or place[mug_short,peg_low_1]")
        return cls(match.group(1), tuple(e.strip() for e in match.group(2).split(",")))

    def __str__(self) -> str:
        return self.key


Skeleton = tuple[SkillCall, ...]
"""Skill calls in the order a planner instantiates them."""


def format_skeleton(skeleton: Sequence[SkillCall]) -> str:
    """``pick[mug] -> place[mug,peg]`` (``(empty)`` for none)."""
    return " -> ".join(call.key for call in skeleton) or "(empty)"


def starts_with(skeleton: Sequence[SkillCall], prefix: Sequence[SkillCall]) -> bool:
    """Whether ``skeleton`` begins with every call of ``prefix``, in order."""
    return len(prefix) <= len(skeleton) and tuple(skeleton[:len(prefix)]) == tuple(prefix)


@dataclass(frozen=True)
class GoalAtom:
    """``verb(object, target)``; ``target`` is ``None`` where the goal leaves it to the planner."""

    verb: str
    object: str
    target: str | None

    def __str__(self) -> str:
        return f"{self.verb}({self.object}, {self.target or ANY})"


def parse_goal(text: str) -> tuple[GoalAtom, ...]:
    """The atoms of ``verb(OBJECT, TARGET) & ...`` in the order written; an object may appear
    in one atom only."""
    atoms = []
    for part in text.split("&"):
        match = _ATOM.fullmatch(part)
        if not match:
            raise BadInputError(f"goal {text!r}: {part.strip()!r} is not VERB(OBJECT, TARGET)",
                                "atoms like hang(mug_short, peg_low_1) joined by &; ? leaves a target open")
        verb, thing, target = match.groups()
        atoms.append(GoalAtom(verb, thing, None if target == ANY else target))
    objects = [a.object for a in atoms]
    repeated = sorted({o for o in objects if objects.count(o) > 1})
    if repeated:
        raise BadInputError(f"goal {text!r} names {', '.join(repeated)} in more than one atom", "one atom per object")
    return tuple(atoms)


@dataclass(frozen=True)
class SymbolicDomain:
    """A domain's hand-written symbolic description, for symbolic planners.

    ``pddl`` the operators (a PDDL domain, STRIPS with types): an action's name is the skill
    it runs, its first parameters the skill's entities, any further ones context (``pick ?o
    ?c`` runs ``pick[?o]`` taken out of container ``?c``); a predicate ``can-NAME`` with the
    skill's arity, where declared, holds for exactly the calls the learned library offers.
    ``objects`` each PDDL object's type (the scene's entities the operators talk about);
    ``facts`` the ground atoms that hold at the start, classified from the twin's state
    (``"(ontable mug_short)"``). A goal atom ``verb(X, T)`` is the PDDL goal ``(verb X T)``,
    ``verb(X, ?)`` is ``(verb-any X)``."""

    pddl: str
    objects: Mapping[str, str]
    facts: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", MappingProxyType(dict(self.objects)))
        object.__setattr__(self, "facts", tuple(self.facts))
        bad = [f for f in self.facts if not re.fullmatch(r"\(\s*[A-Za-z][\w-]*(\s+[A-Za-z_][\w-]*)*\s*\)", f)]
        if bad:
            raise BadInputError(f"symbolic domain: facts {bad} are not ground atoms", "write facts like (ontable mug_short)")


@dataclass(frozen=True)
class PlanningProblem:
    """What a proposer plans for: ``goal`` (words, :func:`parse_goal`), ``skills`` the calls the
    learned library offers (sorted, no repeats), ``entities`` the scene's object names with
    their descriptions in words, ``symbols`` the domain's symbolic description where it has
    one (:class:`SymbolicDomain`; proposers that do not plan symbolically ignore it)."""

    goal: str
    skills: tuple[SkillCall, ...]
    entities: Mapping[str, str] = field(default_factory=dict)
    symbols: SymbolicDomain | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "skills", tuple(sorted(set(self.skills))))
        object.__setattr__(self, "entities", MappingProxyType(dict(self.entities)))
        atoms = parse_goal(self.goal)
        if self.entities:
            named = {a.object for a in atoms} | {a.target for a in atoms if a.target}
            unknown = sorted(named - set(self.entities))
            if unknown:
                raise BadInputError(f"goal {self.goal!r} names {', '.join(unknown)}, not in the scene",
                                    f"the scene's objects: {', '.join(sorted(self.entities))}")

    @property
    def atoms(self) -> tuple[GoalAtom, ...]:
        return parse_goal(self.goal)

    @classmethod
    def of(cls, goal: str, skill_keys: Iterable[str], entities: Mapping[str, str] | None = None,
           symbols: SymbolicDomain | None = None) -> PlanningProblem:
        """From skill keys (``skills.json``'s ``skills``) instead of calls."""
        return cls(goal, tuple(SkillCall.parse(k) for k in skill_keys), entities or {}, symbols)


def achieves(call: SkillCall, atom: GoalAtom) -> bool:
    """Whether ``call`` achieves ``atom``: it acts on ``(object, target)``, or on ``object`` and
    any other anchor when the target is open."""
    return (len(call.entities) == 2 and call.entities[0] == atom.object
            and (call.anchor == atom.target if atom.target is not None else call.anchor != atom.object))


def goal_chains(problem: PlanningProblem) -> tuple[tuple[Skeleton, ...], tuple[SkillCall, ...]]:
    """Per goal atom the chains that achieve it, in the library's order (the calls on the
    object alone, a pick, then one call that :func:`achieves` the atom), and the extras: the
    calls that touch no goal object (opening a door)."""
    goal_objects = {a.object for a in problem.atoms}
    chains = []
    for atom in problem.atoms:
        lead = tuple(c for c in problem.skills if c.entities == (atom.object,))
        chains.append(tuple(lead + (c,) for c in problem.skills if achieves(c, atom)))
    return tuple(chains), tuple(c for c in problem.skills if not goal_objects & set(c.entities))
