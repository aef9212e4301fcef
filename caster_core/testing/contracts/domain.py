"""Checks for Domains: layouts are reproducible and varied, goals are tasks, scripts fit the clock."""

from __future__ import annotations

import numpy as np

from caster_core.plugin import Kind
from caster_core.specs import TaskSpec
from caster_core.testing.contracts.base import CheckContext, contract, expect_clear_error, require


def _first(ctx: CheckContext) -> tuple[object, str, str]:
    domain = ctx.build()
    variants = domain.variants()
    require(isinstance(variants, tuple) and variants and all(isinstance(v, str) for v in variants),
            f"variants() must be a non-empty tuple of names, got {variants!r}")
    return domain, variants[0], domain.demonstration_goal(0)


@contract(Kind.DOMAIN)
def layouts_reproducible_and_varied(ctx: CheckContext) -> None:
    """task(seed, variant, goal) is a TaskSpec, the same for the same arguments (also from a
    fresh instance), and the scenes of seeds 0-2 are not all alike."""
    domain, variant, goal = _first(ctx)
    task = domain.task(0, variant, goal)
    require(isinstance(task, TaskSpec), f"task() returned a {type(task).__name__}, not a TaskSpec")
    again = ctx.build().task(0, variant, goal)
    require(task.model_dump() == again.model_dump(), "the same seed, variant and goal gave different tasks")
    scenes = [domain.task(seed, variant, domain.demonstration_goal(seed)).scene.model_dump_json() for seed in range(3)]
    require(len(set(scenes)) > 1, "seeds 0, 1 and 2 laid out the same scene")


@contract(Kind.DOMAIN)
def goals_are_tasks(ctx: CheckContext) -> None:
    """Every variant's layout 0 has goals; each gives a task with a success predicate, and the
    demonstration goal of a seed in a variant is one of that layout's goals (without a variant:
    the first variant's)."""
    domain, _, _ = _first(ctx)
    variants = domain.variants()
    for variant in variants:
        goals = domain.goals(0, variant)
        require(len(goals) > 0, f"variant '{variant}': layout 0 has no goals")
        for goal in goals:
            require(domain.task(0, variant, goal).success is not None, f"variant '{variant}': goal {goal} has no success predicate")
    for seed in range(3):
        require(domain.demonstration_goal(seed) == domain.demonstration_goal(seed, variants[0]),
                f"seed {seed}: demonstration_goal(seed) is not demonstration_goal(seed, '{variants[0]}')")
        for variant in variants:
            require(domain.demonstration_goal(seed, variant) in domain.goals(seed, variant),
                    f"variant '{variant}': the demonstration goal of seed {seed} is not among its layout's goals")


@contract(Kind.DOMAIN)
def script_fits_the_clock(ctx: CheckContext) -> None:
    """script(task, goal) gives (T, J) joint targets and (T,) gripper targets in [0, 1] on the
    task's clock, and skills in time order inside it whose entities are scene objects."""
    domain, variant, goal = _first(ctx)
    task = domain.task(0, variant, goal)
    q, g, segments = domain.script(task, goal)
    T = task.clock.num_frames
    q, g = np.asarray(q), np.asarray(g)
    require(q.ndim == 2 and q.shape[0] == T and np.isfinite(q).all(), f"joint targets must be finite ({T}, J), got {q.shape}")
    require(g.shape == (T,) and bool(np.all((g >= 0) & (g <= 1))), f"gripper targets must be ({T},) in [0, 1], got {g.shape}")
    require(len(segments) > 0, "the script performs no skill")
    names = set(task.scene.object_names())
    end = 0
    for segment in segments:
        require(segment.start >= end and segment.end <= T, f"segment {segment.key} [{segment.start}, {segment.end}) overlaps or leaves the clock")
        require(set(segment.entities) <= names, f"segment {segment.key} names objects outside the scene")
        end = segment.end


@contract(Kind.DOMAIN)
def unknown_variant_is_a_clear_error(ctx: CheckContext) -> None:
    """A variant the domain does not have is an error naming it."""
    domain, _, goal = _first(ctx)
    expect_clear_error(lambda: domain.task(0, "no_such_variant", goal), "task(0, 'no_such_variant', ...)", "no_such_variant")
