"""The contract suite tests itself: honest fakes pass, each broken fake fails exactly its check."""

from __future__ import annotations

import dataclasses

import pytest

from caster_core.plugin import Kind, PluginSpec
from caster_core.testing import check_plugin, checks_for, parametrize_with_contracts
from caster_core.testing.contracts.base import (
    Check,
    CheckContext,
    all_checks,
    run_check,
)
from caster_core.testing.fakes.broken import (
    BROKEN_KEYERROR_TASK_SUITE,
    BROKEN_SPECS,
    INTENDED_FAILURES,
)
from caster_core.testing.fakes.features import FAKE_FEATURE_EXTRACTOR
from caster_core.testing.fakes.perception import (
    FAKE_DEPTH_ESTIMATOR,
    FAKE_SEGMENTER,
    FAKE_TRACKER,
)
from caster_core.testing.fakes.planner import FAKE_PLANNER
from caster_core.testing.fakes.planning import FAKE_SKELETON_PROPOSER
from caster_core.testing.fakes.policy import FAKE_POLICY
from caster_core.testing.fakes.simulator import FAKE_SIMULATOR
from caster_core.testing.fakes.tasks import (
    FAKE_RELATION_PROPOSER,
    FAKE_TASK_SUITE,
    FAKE_TWIN_BUILDER,
)
from caster_core.testing.fakes.transit import FAKE_TRANSIT_PLANNER
from caster_core.testing.fakes.validator import FAKE_VALIDATOR
from caster_core.testing.fakes.video import FAKE_VIDEO_GENERATOR

HONEST: tuple[PluginSpec, ...] = (
    FAKE_VIDEO_GENERATOR,
    FAKE_VALIDATOR,
    FAKE_DEPTH_ESTIMATOR,
    FAKE_SEGMENTER,
    FAKE_TRACKER,
    FAKE_FEATURE_EXTRACTOR,
    FAKE_SIMULATOR,
    FAKE_TASK_SUITE,
    FAKE_RELATION_PROPOSER,
    FAKE_TWIN_BUILDER,
    FAKE_SKELETON_PROPOSER,
    FAKE_TRANSIT_PLANNER,
    FAKE_PLANNER,
    FAKE_POLICY,
)


def _failures(report) -> str:  # noqa: ANN001 - a CheckReport
    return "\n".join(f"{r.check}: {r.message}\n{r.detail}" for r in report.failed)


@pytest.mark.parametrize("spec", HONEST, ids=lambda s: s.name)
def test_honest_fake_passes_every_check(spec: PluginSpec) -> None:
    report = check_plugin(spec)
    own = [r.check for r in report.results if r.check.startswith(f"{spec.kind.value}.")]
    assert len(own) >= 2, f"only {own} of its kind ran"
    assert report.passed, _failures(report)
    slow = [(r.check, round(r.duration_s, 3)) for r in report.results if r.duration_s > 1.0]
    assert not slow, f"checks over 1 s: {slow}"


@pytest.mark.parametrize("spec", BROKEN_SPECS, ids=lambda s: s.name)
def test_broken_fake_fails_exactly_its_check(spec: PluginSpec) -> None:
    intended = INTENDED_FAILURES[spec.name]
    report = check_plugin(spec)
    assert intended in [r.check for r in report.results], f"{intended} did not run"
    assert [r.check for r in report.failed] == [intended], _failures(report)


def test_every_broken_fake_is_listed_once() -> None:
    assert sorted(s.name for s in BROKEN_SPECS) == sorted(INTENDED_FAILURES)
    assert all(s.name.startswith("broken_fake_") for s in BROKEN_SPECS)
    registered = {c.name for c in all_checks()}
    assert set(INTENDED_FAILURES.values()) <= registered


def test_checks_for_selects_by_kind_and_capability() -> None:
    simulator = {c.name for c in checks_for(FAKE_SIMULATOR)}
    assert "simulator.render_shapes" in simulator
    assert {"common.config_round_trips", "simulator.batched_equals_sequential"} <= simulator
    assert all(c.kind in (None, Kind.SIMULATOR) for c in checks_for(FAKE_SIMULATOR))
    without_render = {c.name for c in checks_for(dataclasses.replace(FAKE_SIMULATOR, capabilities=FAKE_SIMULATOR.capabilities - {"render"}))}
    assert simulator - without_render == {"simulator.render_shapes"}
    plain = {c.name for c in checks_for(dataclasses.replace(FAKE_SIMULATOR, capabilities=frozenset()))}
    assert simulator - plain == {"simulator.render_shapes", "simulator.advance_in_pieces_equals_one_rollout",
                                 "simulator.unstable_advance_leaves_state"}
    tracker = {c.name for c in checks_for(FAKE_TRACKER)}
    plain_tracker = {c.name for c in checks_for(dataclasses.replace(FAKE_TRACKER, capabilities=frozenset()))}
    assert tracker - plain_tracker == {"tracker.recovers_synthetic_motion"}
    assert "tracker.lost_target_lowers_confidence" in plain_tracker
    validator = {c.name for c in checks_for(FAKE_VALIDATOR)}
    assert not any(name.startswith(("simulator.", "tracker.")) for name in validator)


def test_check_raising_a_non_assertion_is_a_failure_with_its_type() -> None:
    def explodes(ctx: CheckContext) -> None:
        raise ZeroDivisionError("divided by nothing")

    result = run_check(Check("validator.explodes", Kind.VALIDATOR, explodes), FAKE_VALIDATOR)
    assert not result.passed
    assert result.message == "ZeroDivisionError: divided by nothing"
    assert "Traceback" in result.detail
    # A plugin's own exception inside a real check is reported the same way.
    report = check_plugin(BROKEN_KEYERROR_TASK_SUITE, select=["unknown_name"])
    (failed,) = report.failed
    assert failed.message.startswith("KeyError")


@parametrize_with_contracts(FAKE_SIMULATOR)
def test_fake_simulator_through_the_pytest_door(contract) -> None:  # noqa: ANN001 - the check runner
    contract()
