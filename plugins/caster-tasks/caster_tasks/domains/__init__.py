"""Skill domains: layouts, goals and scripted teleoperators (one module per domain)."""

from __future__ import annotations

from collections.abc import Sequence

from caster_core.errors import BadInputError

__all__ = ["check_variant"]


def check_variant(domain: str, variant: str, variants: Sequence[str]) -> None:
    """A :class:`BadInputError` naming ``domain``'s variants unless ``variant`` is one."""
    if variant not in variants:
        raise BadInputError(f"{domain}: no variant '{variant}'", f"variants: {', '.join(variants)}")
