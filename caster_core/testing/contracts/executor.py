"""Checks for Executors."""

from __future__ import annotations

import operator
from functools import partial

from caster_core.plugin import Kind
from caster_core.testing.contracts.base import CheckContext, contract, require


def _fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("item three fails")
    return x


@contract(Kind.EXECUTOR)
def maps_in_order(ctx: CheckContext) -> None:
    """map returns fn(item) for every item, in input order, and handles an empty list."""
    executor = ctx.build()
    require(executor.max_workers >= 1, f"max_workers must be >= 1, got {executor.max_workers}")
    items = list(range(23))
    result = executor.map(partial(operator.mul, 3), items)
    require(result == [3 * i for i in items], f"map returned {result}")
    require(executor.map(abs, []) == [], "map over no items must return []")


@contract(Kind.EXECUTOR)
def propagates_errors(ctx: CheckContext) -> None:
    """An exception raised by fn reaches the caller."""
    try:
        ctx.build().map(_fail_on_three, list(range(6)))
    except ValueError as exc:
        require("item three" in str(exc), f"a different error came back: {exc}")
        return
    raise AssertionError("the error of one item was swallowed")
