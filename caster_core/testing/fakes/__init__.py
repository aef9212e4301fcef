"""Fakes for tests only, named as fakes: small honest implementations of each protocol.

Import the module of the kind you need, or use every honest fake at once, for example from a
subprocess: ``CASTER_PLUGINS=caster_core.testing.fakes:fake_specs caster pipeline run ...``.
"""

from __future__ import annotations

from caster_core.plugin import PluginSpec


def fake_specs() -> list[PluginSpec]:
    """The specs of every honest fake (the broken ones live in :mod:`.broken`)."""
    from caster_core.testing.fakes import (
        features,
        perception,
        planner,
        planning,
        policy,
        simulator,
        skills,
        tasks,
        temporal,
        transit,
        validator,
        video,
    )

    return [
        video.FAKE_VIDEO_GENERATOR,
        validator.FAKE_VALIDATOR,
        perception.FAKE_DEPTH_ESTIMATOR,
        perception.FAKE_SEGMENTER,
        perception.FAKE_TRACKER,
        features.FAKE_FEATURE_EXTRACTOR,
        simulator.FAKE_SIMULATOR,
        skills.FAKE_SKILL_SAMPLER,
        skills.FAKE_EFFECT_MODEL,
        tasks.FAKE_TASK_SUITE,
        tasks.FAKE_RELATION_PROPOSER,
        tasks.FAKE_TWIN_BUILDER,
        temporal.FAKE_TEMPORAL_SEGMENTER,
        planning.FAKE_SKELETON_PROPOSER,
        planner.FAKE_PLANNER,
        transit.FAKE_TRANSIT_PLANNER,
        policy.FAKE_POLICY,
    ]
