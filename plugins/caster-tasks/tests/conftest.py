"""Fixtures shared by the domain tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def twin():
    """A MuJoCo simulator, one per test module."""
    from caster_core.plugin import Kind
    from caster_core.registry import Registry

    simulator = Registry.discover().create(Kind.SIMULATOR, "mujoco")
    yield simulator
    simulator.close()
