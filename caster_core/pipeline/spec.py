"""Loading a pipeline spec: YAML, ``--set`` overrides, then validation against the installed
plugins, so that every error names the exact field (``stages.optimizer.cem.population``).

The ``stages`` block has one key per stage; the key is the plugin kind it takes
(:data:`STAGES`), the value ``{plugin: NAME, ...that plugin's config}``.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import Field, create_model

from caster_core.errors import SpecError, UnknownPluginError
from caster_core.plugin import Kind, PluginSpec
from caster_core.registry import Registry
from caster_core.specs import PipelineSpec, PluginConfig, StrictModel
from caster_core.yamlio import load_yaml, validate


@dataclass(frozen=True)
class StageInfo:
    """A stage the runner knows: its spec key (= plugin kind), what it needs, what it does."""

    key: str
    requires: tuple[str, ...]
    summary: str

    @property
    def kind(self) -> Kind:
        return Kind(self.key)


STAGES: tuple[StageInfo, ...] = (
    StageInfo("simulator", (), "the physics twin; renders the observation when none is given"),
    StageInfo("segmenter", (), "first-frame object masks on the observation"),
    StageInfo("twin_builder", ("segmenter",), "the twin's scene built from the observation and its masks"),
    StageInfo("video_generator", (), "one video per seed first_video_seed .. first_video_seed + num_videos - 1"),
    StageInfo("validator", ("video_generator",), "keeps the videos that show the task"),
    StageInfo("depth_estimator", ("video_generator",), "per-frame depth for videos without it"),
    StageInfo("tracker", ("video_generator",), "6-DoF object tracks of each kept video"),
    StageInfo("feature_extractor", ("tracker",), "the feature reference and weights across videos"),
    StageInfo("optimizer", ("simulator", "feature_extractor"),
              "video-seeded optimization in the twin; the chosen trajectories executed in evaluation worlds"),
)
STAGE_KEYS = tuple(s.key for s in STAGES)


@dataclass(frozen=True)
class StagePlan:
    """One configured stage: its key, the plugin's spec and its validated config."""

    key: str
    spec: PluginSpec
    config: PluginConfig


@dataclass(frozen=True)
class ResolvedPipeline:
    """A validated spec with every stage's plugin looked up and relative paths made absolute."""

    spec: PipelineSpec
    stages: tuple[StagePlan, ...]
    base_dir: Path

    def stage(self, key: str) -> StagePlan | None:
        return next((s for s in self.stages if s.key == key), None)

    def to_data(self) -> dict[str, Any]:
        """The resolved spec as plain data (what ``spec.yaml`` in the run directory holds)."""
        data = self.spec.model_dump(mode="json", exclude={"stages"})
        data["stages"] = {s.key: {"plugin": s.spec.name, **s.config.model_dump(mode="json")} for s in self.stages}
        return data


def apply_overrides(data: Any, overrides: Iterable[str]) -> dict[str, Any]:
    """Apply ``a.b=c`` overrides (``c`` parsed as a YAML value) to a copy of ``data``."""
    if not isinstance(data, dict):
        raise SpecError("the spec must be a mapping at the top level", "see docs/concepts.md for the spec format")
    result = yaml.safe_load(yaml.safe_dump(data))
    for override in overrides:
        key, sep, raw = override.partition("=")
        if not sep or not key.strip():
            raise SpecError(f"--set {override!r}: expected KEY=VALUE", "for example --set num_videos=8 or --set stages.validator.threshold=0.8")
        try:
            value = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError as exc:
            raise SpecError(f"--set {override!r}: the value is not valid YAML", "quote it") from exc
        node = result
        parts = key.strip().split(".")
        for i, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise SpecError(f"--set {override!r}: {'.'.join(parts[: i + 1])} is not a mapping", "set the parent key instead")
            node = child
        node[parts[-1]] = value
    return result


def _stage_block_model(spec: PluginSpec) -> type[PluginConfig]:
    return create_model(
        f"{spec.kind.value}.{spec.name}",
        __base__=spec.config,
        plugin=(Literal[spec.name], Field(description=f"Use the {spec.kind.value} plugin '{spec.name}'.")),
    )


def stages_model(registry: Registry) -> type[StrictModel]:
    """A model of the ``stages`` block: per stage an optional union of its installed plugins'
    configs, discriminated by ``plugin``."""
    fields: dict[str, Any] = {}
    for stage in STAGES:
        blocks = [_stage_block_model(registry.get(stage.kind, name)) for name in registry.names(stage.kind)]
        if not blocks:
            continue
        union: Any = blocks[0] if len(blocks) == 1 else Annotated[Union[tuple(blocks)], Field(discriminator="plugin")]  # noqa: UP007
        fields[stage.key] = (union | None, Field(default=None, description=f"{stage.kind.value}: {stage.summary}."))
    return create_model("Stages", __base__=StrictModel, **fields)


def pipeline_model(registry: Registry) -> type[PipelineSpec]:
    """:class:`PipelineSpec` with ``stages`` typed by the installed plugins (for schemas and
    validation)."""
    return create_model(
        "PipelineSpec",
        __base__=PipelineSpec,
        stages=(stages_model(registry), Field(description="One block per stage: {plugin: NAME, ...that plugin's config}.")),
    )


def _check_stage_names(stages: Any, registry: Registry, source: str) -> None:
    """Plugin names and stage keys, checked before pydantic so errors can suggest names."""
    if not isinstance(stages, Mapping):
        raise SpecError(f"{source}: stages: expected a mapping of stage -> {{plugin: NAME, ...}}", "see docs/concepts.md for the stages")
    for key, block in stages.items():
        if key not in STAGE_KEYS:
            close = difflib.get_close_matches(str(key), STAGE_KEYS, n=1)
            hint = (f"did you mean '{close[0]}'? " if close else "") + f"stages: {', '.join(STAGE_KEYS)}"
            raise SpecError(f"{source}: stages.{key}: unknown stage", hint)
        if not isinstance(block, Mapping) or "plugin" not in block:
            raise SpecError(f"{source}: stages.{key}: expected {{plugin: NAME, ...config}}", f"name one of: {', '.join(registry.names(key)) or 'none installed'}")
        try:
            registry.get(key, str(block["plugin"]))
        except UnknownPluginError as exc:
            raise UnknownPluginError(f"{source}: stages.{key}.plugin: {exc.message}", exc.hint) from exc
    for stage in STAGES:
        if stage.key in stages:
            missing = [r for r in stage.requires if r not in stages]
            if missing:
                raise SpecError(f"{source}: stages.{stage.key}: needs stage {', '.join(missing)}", f"add a stages.{missing[0]} block")


def _absolute(value: Any, base: Path) -> Any:
    if isinstance(value, Path):
        value = value.expanduser()
        return value if value.is_absolute() else base / value
    if isinstance(value, (list, tuple)):
        return type(value)(_absolute(v, base) for v in value)
    return value


def _resolve_paths(config: PluginConfig, base: Path) -> PluginConfig:
    updates = {}
    for name in type(config).model_fields:
        value = getattr(config, name)
        absolute = _absolute(value, base)
        if absolute is not value:
            updates[name] = absolute
    return config.model_copy(update=updates) if updates else config


def resolve(data: Any, registry: Registry, source: str = "spec", base_dir: Path | None = None) -> ResolvedPipeline:
    """Validate spec data against the installed plugins.

    Each stage block is validated against its own plugin's config, so an error's dotted path
    is the path in the YAML file (``stages.optimizer.population``).
    """
    if not isinstance(data, Mapping):
        raise SpecError(f"{source}: the spec must be a mapping at the top level", "see docs/concepts.md for the spec format")
    stages = data.get("stages", {})
    _check_stage_names(stages, registry, source)
    validated = validate(PipelineSpec, data, source)
    base = (base_dir or Path.cwd()).resolve()
    plans = []
    for stage in STAGES:
        if stage.key not in stages:
            continue
        block = dict(stages[stage.key])
        plugin = registry.get(stage.key, str(block.pop("plugin")))
        config = validate(
            plugin.config, block, source, f"run `caster plugins show {plugin.name}` to see its fields", ("stages", stage.key)
        )
        plans.append(StagePlan(stage.key, plugin, _resolve_paths(config, base)))
    updates: dict[str, Any] = {"stages": {}}
    if validated.observation is not None:
        updates["observation"] = _absolute(validated.observation, base)
    task = validated.task
    if isinstance(task, Path) or str(task).endswith((".yaml", ".yml")):
        updates["task"] = _absolute(Path(task), base)
    return ResolvedPipeline(spec=validated.model_copy(update=updates), stages=tuple(plans), base_dir=base)


def load_pipeline(path: Path, registry: Registry, overrides: Iterable[str] = ()) -> ResolvedPipeline:
    """Read, override and validate the pipeline spec at ``path``."""
    data = apply_overrides(load_yaml(path), overrides)
    return resolve(data, registry, source=str(path), base_dir=path.resolve().parent)
