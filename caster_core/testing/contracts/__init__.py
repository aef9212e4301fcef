"""The contract suite: importing this package registers every built-in check."""

from caster_core.testing.contracts import (  # noqa: F401
    common,
    depth_estimator,
    domain,
    effect_model,
    executor,
    feature_extractor,
    optimizer,
    relation_proposer,
    segmenter,
    simulator,
    skeleton_proposer,
    skill_sampler,
    task_suite,
    temporal_segmenter,
    tracker,
    twin_builder,
    validator,
    video_generator,
)
from caster_core.testing.contracts.base import (
    Check,
    CheckContext,
    CheckReport,
    CheckResult,
    ContractFailure,
    all_checks,
    check_plugin,
    checks_for,
    contract,
    parametrize_with_contracts,
    require,
)

__all__ = [
    "Check",
    "CheckContext",
    "CheckReport",
    "CheckResult",
    "ContractFailure",
    "all_checks",
    "check_plugin",
    "checks_for",
    "contract",
    "parametrize_with_contracts",
    "require",
]
