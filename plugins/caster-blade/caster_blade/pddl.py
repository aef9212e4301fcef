"""The ``pddl`` SkeletonProposer: skeletons from a domain's hand-written PDDL operators, solved
by pyperplan (BLADE's planning).

The problem's :class:`~caster_core.planning.SymbolicDomain` gives the operators, the objects and
the facts classified from the twin at the start. To them the proposer adds ``(can-NAME e...)``
for every call the learned library offers (where the domain declares ``can-NAME``), so a plan
uses learned skills only, and writes the goal: ``verb(X, T)`` as ``(verb X T)``, ``verb(X, ?)``
as ``(verb-any X)``. pyperplan parses and grounds the task (its operators then sorted by name, so
that the answer does not depend on Python's string hashing) and its breadth-first search finds
the shortest plan. A plan's actions become skill calls by name, each keeping as many parameters
as the skill has entities.

Alternatives, for a planner that could not instantiate a skeleton: a breadth-first enumeration
of the grounded task's plans up to ``extra_steps`` actions longer than the shortest, in the same
order (shorter first, then operators by name; the first is pyperplan's plan), each path without
a repeated state, paths that start with a failed prefix cut. Grounding keeps the operators no
goal needs, so an alternative may add a call the shortest plan did without (open a door first). Nothing here knows geometry: a plan
that the symbols allow but the scene does not is the planner's to find out.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence
from typing import Any

from pyperplan.grounding import ground
from pyperplan.pddl.parser import Parser
from pyperplan.search import breadth_first_search

from caster_blade.specs import PddlConfig
from caster_core.errors import BadInputError
from caster_core.planning import GoalAtom, PlanningProblem, Skeleton, SkillCall, SymbolicDomain, achieves, starts_with

__all__ = ["PddlProposer", "problem_pddl"]

_DOMAIN_NAME = re.compile(r"\(\s*domain\s+([A-Za-z][\w-]*)\s*\)", re.IGNORECASE)


def _goal_fact(atom: GoalAtom) -> str:
    return f"({atom.verb} {atom.object} {atom.target})" if atom.target is not None else f"({atom.verb}-any {atom.object})"


def problem_pddl(problem: PlanningProblem, symbols: SymbolicDomain) -> str | None:
    """The PDDL problem of ``problem`` in ``symbols`` (module docstring); None where the goal
    names something the symbols do not know (no plan can reach it)."""
    match = _DOMAIN_NAME.search(symbols.pddl)
    if not match:
        raise BadInputError("skeleton_proposer 'pddl': the symbolic domain has no (domain NAME)", "write the operators as a PDDL domain")
    atoms = problem.atoms
    if any(a.object not in symbols.objects or (a.target is not None and a.target not in symbols.objects) for a in atoms):
        return None
    declared = {name.lower() for name in re.findall(r"\(\s*(can-[A-Za-z][\w-]*)\s", symbols.pddl)}
    offered = [f"(can-{c.name} {' '.join(c.entities)})" for c in problem.skills
               if f"can-{c.name}".lower() in declared and all(e in symbols.objects for e in c.entities)]
    objects = " ".join(f"{name} - {kind}" for name, kind in sorted(symbols.objects.items()))
    return (f"(define (problem goal) (:domain {match.group(1)})\n  (:objects {objects})\n"
            f"  (:init {' '.join((*symbols.facts, *offered))})\n"
            f"  (:goal (and {' '.join(_goal_fact(a) for a in atoms)})))\n")


class PddlProposer:
    """Skeletons by symbolic planning (module docstring)."""

    def __init__(self, config: PddlConfig | None = None) -> None:
        self.config = config or PddlConfig()
        self._tasks: dict[tuple[Any, ...], Any] = {}

    def propose(self, problem: PlanningProblem, failed_prefixes: Sequence[Skeleton] = (), limit: int = 8) -> tuple[Skeleton, ...]:
        """Up to ``limit`` skeletons for ``problem``, shortest first, none starting with any of
        ``failed_prefixes``."""
        if limit < 1:
            raise BadInputError(f"skeleton_proposer 'pddl': limit must be at least 1, got {limit}", "ask for one skeleton or more")
        if problem.symbols is None:
            raise BadInputError("skeleton_proposer 'pddl': the problem carries no symbolic domain",
                                "plan in a domain whose plugin describes it symbolically (mug_tree, cabinet), or use --proposer enumerate")
        task = self._task(problem, problem.symbols)
        if task is None:
            return ()
        shortest = breadth_first_search(task)
        if shortest is None:
            return ()
        failed = tuple(tuple(p) for p in failed_prefixes)
        arity = {c.name: len(c.entities) for c in problem.skills}
        offered = set(problem.skills)
        out: list[Skeleton] = []
        for operators in self._plans(task, len(shortest) + self.config.extra_steps, failed, arity):
            skeleton = _skeleton(operators, arity)
            if skeleton is None or skeleton in out or not set(skeleton) <= offered:
                continue
            if not all(any(achieves(c, atom) for c in skeleton) for atom in problem.atoms):
                continue
            out.append(skeleton)
            if len(out) == limit:
                break
        return tuple(out)

    def _task(self, problem: PlanningProblem, symbols: SymbolicDomain) -> Any:
        key = (problem.goal, problem.skills, symbols.pddl, symbols.facts, tuple(sorted(symbols.objects.items())))
        if key not in self._tasks:
            text = problem_pddl(problem, symbols)
            task = None
            if text is not None:
                parser = Parser(None)
                parser.domInput, parser.probInput = symbols.pddl, text
                try:
                    task = ground(parser.parse_problem(parser.parse_domain(read_from_file=False), read_from_file=False),
                                  remove_irrelevant_operators=False)
                except (SyntaxError, ValueError, KeyError, AttributeError) as exc:
                    raise BadInputError(f"skeleton_proposer 'pddl': the symbolic domain does not parse: {exc}",
                                        "check the domain's PDDL (STRIPS with types) and its facts") from None
                task.operators = sorted(task.operators, key=lambda op: op.name)
            self._tasks[key] = task
        return self._tasks[key]

    def _plans(self, task: Any, max_length: int, failed: tuple[Skeleton, ...], arity: dict[str, int]) -> Iterator[list[Any]]:
        """The task's plans of at most ``max_length`` actions, breadth-first (module docstring)."""
        layer: list[tuple[frozenset[str], tuple[Any, ...], frozenset[frozenset[str]]]] = [
            (task.initial_state, (), frozenset({task.initial_state}))]
        visited = 0
        for _ in range(max_length + 1):
            following = []
            for state, path, seen in layer:
                if task.goal_reached(state):
                    yield list(path)
                    continue
                for operator, after in task.get_successor_states(state):
                    visited += 1
                    if visited > self.config.max_nodes:
                        return
                    if after in seen:
                        continue
                    longer = path + (operator,)
                    calls = _skeleton(longer, arity)
                    if calls is None or any(starts_with(calls, f) for f in failed):
                        continue
                    following.append((after, longer, seen | {after}))
            layer = following
            if not layer:
                return


def _skeleton(operators: Sequence[Any], arity: dict[str, int]) -> Skeleton | None:
    """Ground operators ``(name a b ...)`` as skill calls; None where one names no skill."""
    calls = []
    for operator in operators:
        words = operator.name.strip("()").split()
        name = words[0]
        if name not in arity or len(words) - 1 < arity[name]:
            return None
        calls.append(SkillCall(name, tuple(words[1:1 + arity[name]])))
    return tuple(calls)

