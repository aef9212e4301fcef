"""What a plugin declares: a light :class:`PluginSpec` that an entry point names.

A spec module imports nothing heavy: it holds the config model and names the factory as a
``"module:attribute"`` string, imported only when the plugin is built. An entry point in group
``caster.<kind>s`` (see :data:`ENTRY_POINT_GROUPS`) whose name is the plugin's name points at
the spec::

    [project.entry-points."caster.optimizers"]
    cem = "caster_optim.specs:CEM"
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from caster_core.errors import ConfigError, PluginLoadError
from caster_core.specs import EmptyConfig, PluginConfig


class Kind(StrEnum):
    """Plugin kinds, one entry-point group each."""

    VIDEO_GENERATOR = "video_generator"
    VALIDATOR = "validator"
    DEPTH_ESTIMATOR = "depth_estimator"
    SEGMENTER = "segmenter"
    TRACKER = "tracker"
    FEATURE_EXTRACTOR = "feature_extractor"
    SIMULATOR = "simulator"
    OPTIMIZER = "optimizer"
    TWIN_BUILDER = "twin_builder"
    RELATION_PROPOSER = "relation_proposer"
    TASK_SUITE = "task_suite"
    EXECUTOR = "executor"
    DOMAIN = "domain"
    TEMPORAL_SEGMENTER = "temporal_segmenter"
    SKILL_SAMPLER = "skill_sampler"
    EFFECT_MODEL = "effect_model"
    SKELETON_PROPOSER = "skeleton_proposer"
    TRANSIT_PLANNER = "transit_planner"
    PLANNER = "planner"
    POLICY = "policy"


ENTRY_POINT_GROUPS: dict[Kind, str] = {
    Kind.VIDEO_GENERATOR: "caster.video_generators",
    Kind.VALIDATOR: "caster.validators",
    Kind.DEPTH_ESTIMATOR: "caster.depth_estimators",
    Kind.SEGMENTER: "caster.segmenters",
    Kind.TRACKER: "caster.trackers",
    Kind.FEATURE_EXTRACTOR: "caster.feature_extractors",
    Kind.SIMULATOR: "caster.simulators",
    Kind.OPTIMIZER: "caster.optimizers",
    Kind.TWIN_BUILDER: "caster.twin_builders",
    Kind.RELATION_PROPOSER: "caster.relation_proposers",
    Kind.TASK_SUITE: "caster.tasks",
    Kind.EXECUTOR: "caster.executors",
    Kind.DOMAIN: "caster.domains",
    Kind.TEMPORAL_SEGMENTER: "caster.temporal_segmenters",
    Kind.SKILL_SAMPLER: "caster.skill_samplers",
    Kind.EFFECT_MODEL: "caster.effect_models",
    Kind.SKELETON_PROPOSER: "caster.skeleton_proposers",
    Kind.TRANSIT_PLANNER: "caster.transit_planners",
    Kind.PLANNER: "caster.planners",
    Kind.POLICY: "caster.policies",
}

CONTRACT_VERSION = 1
"""The contract version this core checks; a plugin declaring a newer one is reported broken."""


@dataclass(frozen=True)
class PluginSpec:
    """Everything the core needs to list, configure, build and check a plugin.

    ``factory`` is ``"module:attribute"`` (imported lazily) or a callable; it is called with
    the validated config and returns the plugin object. ``capabilities`` are optional features
    the contract suite checks when declared (for example ``render`` for a simulator).
    ``check_config`` (``"module:attribute"`` or a callable) takes an empty folder, may write
    fixture files there, and returns the config the contract checks build the plugin with;
    by default they use the config model's defaults.
    """

    kind: Kind
    name: str
    factory: str | Callable[[Any], Any]
    config: type[PluginConfig] = EmptyConfig
    summary: str = ""
    contract_version: int = CONTRACT_VERSION
    capabilities: frozenset[str] = field(default_factory=frozenset)
    install_hint: str = ""
    check_config: str | Callable[[Path], Mapping[str, Any]] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", Kind(self.kind))
        object.__setattr__(self, "capabilities", frozenset(self.capabilities))
        if not (isinstance(self.config, type) and issubclass(self.config, PluginConfig)):
            raise TypeError(f"plugin '{self.name}': config must be a PluginConfig subclass")
        if isinstance(self.factory, str) and ":" not in self.factory:
            raise TypeError(f"plugin '{self.name}': factory must be 'module:attribute', got {self.factory!r}")

    def validate_config(self, config: PluginConfig | Mapping[str, Any] | None = None) -> PluginConfig:
        """The config as this plugin's model; raises :class:`ConfigError` naming the field."""
        if isinstance(config, self.config):
            return config
        data = config.model_dump() if isinstance(config, PluginConfig) else dict(config or {})
        try:
            return self.config.model_validate(data)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"]) or "(config)"
            raise ConfigError(
                f"{self.kind.value} '{self.name}': {where}: {first['msg']}",
                f"run `caster plugins show {self.name}` to see its fields",
            ) from exc

    def load_factory(self) -> Callable[[Any], Any]:
        """Import the factory (the heavy import happens here, not when listing)."""
        return self._resolve(self.factory)

    def contract_config(self, folder: Path) -> PluginConfig:
        """The config contract checks use; ``folder`` is an empty scratch folder."""
        if self.check_config is None:
            return self.validate_config(None)
        return self.validate_config(self._resolve(self.check_config)(folder))

    def _resolve(self, target: str | Callable[..., Any]) -> Callable[..., Any]:
        if callable(target):
            return target
        module_name, _, attribute = target.partition(":")
        try:
            found: Any = importlib.import_module(module_name)
            for part in attribute.split("."):
                found = getattr(found, part)
        except Exception as exc:  # an optional dependency missing, a bug in the module, ...
            raise PluginLoadError(
                f"{self.kind.value} '{self.name}' cannot be built: {type(exc).__name__}: {exc}",
                self.install_hint or f"check the distribution that provides '{module_name}'",
            ) from exc
        return found

    def create(self, config: PluginConfig | Mapping[str, Any] | None = None) -> Any:
        """Validate ``config`` and build the plugin object."""
        return self.load_factory()(self.validate_config(config))
