"""Stack pipelines: demonstrations recorded, skills learned, and a bench of planned trials, from
one spec (``pipeline: stack``).

A stack spec names a Domain, how to record its demonstrations (``demos``), how to learn skills
from them (``skills``; or ``skills.folder``, skills learned before), the bench (``bench``: the
method's name, variants, fixed trial seeds) and one plugin block per planning stage
(:data:`STACK_STAGES`). ``caster pipeline run SPEC`` then writes to the run directory:

- ``demos/seed_XXXX/``: :func:`caster_core.demo_recording.record_demos`;
- ``skills/``: :func:`caster_core.skill_training.train_skills` (kept once ``skills.json`` is
  there);
- ``bench/``: :func:`caster_core.stack.run_bench` with ``summary.json`` and ``table.md``;
- ``spec.yaml`` (the resolved spec) and ``summary.json`` (the bench's counts).

``--resume`` keeps every demonstration, the skills and the trials already written.
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, field_validator

from caster_core.errors import BadInputError, SpecError, UnknownPluginError
from caster_core.planning import ReplanMode
from caster_core.plugin import Kind, PluginSpec
from caster_core.registry import Registry
from caster_core.specbase import FORMAT_VERSION, StrictModel
from caster_core.specs import PluginConfig
from caster_core.yamlio import load_yaml, validate

__all__ = ["STACK_STAGES", "ResolvedStackPipeline", "StackPipelineSpec", "is_stack_spec", "load_stack_pipeline", "run_stack_pipeline"]

STACK_STAGES: dict[str, tuple[Kind, str]] = {
    "planner": (Kind.PLANNER, "stack_dfs"),
    "skeleton_proposer": (Kind.SKELETON_PROPOSER, "enumerate"),
    "transit_planner": (Kind.TRANSIT_PLANNER, "ompl"),
    "simulator": (Kind.SIMULATOR, "mujoco"),
}
"""Stage key -> (plugin kind, default plugin). A stage left out takes its default."""


def _seed_list(value: Any) -> Any:
    if isinstance(value, str):
        from caster_core.cli.videos import parse_seeds

        return parse_seeds(value)
    return value


class DemosSpec(StrictModel):
    """Which demonstrations to record."""

    seeds: list[int] = Field(default_factory=lambda: list(range(20)), min_length=1, description="Layout seeds (a list, or '0-19').")
    variant: str | None = Field(default=None, description="Layout family (null: the domain's first).")
    stride: int = Field(default=4, ge=1, description="Camera frames every this many clock frames.")

    _seeds = field_validator("seeds", mode="before")(_seed_list)


class ModelBlock(StrictModel, extra="allow"):
    """``{plugin: NAME, ...that plugin's config}``."""

    plugin: str = Field(min_length=1, description="The plugin's name.")


class SkillsSpec(StrictModel):
    """How to learn the skills (or where they were learned)."""

    folder: Path | None = Field(default=None, description="Skills learned before (`caster skills train`); null: learn them here.")
    horizon: int = Field(default=32, ge=2, description="Action rows per skill example.")
    seed: int = Field(default=0, ge=0, description="Seed of the point subsample and the training.")
    temporal_segmenter: str = Field(default="contact", description="TemporalSegmenter plugin.")
    segmenter: str = Field(default="colour_depth", description="Segmenter plugin for the entities' points.")
    sampler: ModelBlock = Field(default_factory=lambda: ModelBlock(plugin="dp3_diffusion"), description="SkillSampler block.")
    effect_model: ModelBlock = Field(default_factory=lambda: ModelBlock(plugin="dp3_diffusion"), description="EffectModel block.")


class BenchSpec(StrictModel):
    """The trials."""

    method: str = Field(default="stack", min_length=1, description="Name of this configuration in the table.")
    variants: list[str] = Field(default_factory=lambda: ["sc", "gc", "lh"], min_length=1, description="Layout families.")
    seeds: list[int] = Field(default_factory=lambda: list(range(5000, 5010)), min_length=1, description=(
        "Trial layouts' seeds, fixed before development; no demonstration may use them."))
    videos: int = Field(default=1, ge=0, description="Rollout videos for this many trials per variant.")
    replan: ReplanMode = Field(default="off", description=(
        "off: each plan open loop; hand_empty: run it up to the next time the hand is empty, look at the twin again and plan what is left; "
        "skill: the same after every skill."))

    _seeds = field_validator("seeds", mode="before")(_seed_list)


class StackPipelineSpec(StrictModel):
    """A stack pipeline (module docstring)."""

    format: Literal[1] = Field(default=FORMAT_VERSION, description="Pipeline format version.")
    pipeline: Literal["stack"] = Field(description="This kind of pipeline.")
    name: str = Field(min_length=1, description="Pipeline name: the default run directory is runs/NAME.")
    domain: str = Field(min_length=1, description="An installed Domain, e.g. mug_tree.")
    demos: DemosSpec = Field(default_factory=DemosSpec, description="The demonstrations to learn from.")
    skills: SkillsSpec = Field(default_factory=SkillsSpec, description="How to learn the skills.")
    bench: BenchSpec = Field(default_factory=BenchSpec, description="The trials.")
    stages: dict[str, Any] = Field(default_factory=dict, description="One block per planning stage: {plugin: NAME, ...config}.")


@dataclass(frozen=True)
class ResolvedStackPipeline:
    """A validated stack spec with each stage's plugin and config."""

    spec: StackPipelineSpec
    stages: Mapping[str, tuple[PluginSpec, PluginConfig]]
    base_dir: Path

    def to_data(self) -> dict[str, Any]:
        data = self.spec.model_dump(mode="json", exclude={"stages"})
        data["stages"] = {k: {"plugin": p.name, **c.model_dump(mode="json")} for k, (p, c) in self.stages.items()}
        return data


def is_stack_spec(data: Any) -> bool:
    """Whether spec data is a stack pipeline's (``pipeline: stack``)."""
    return isinstance(data, Mapping) and data.get("pipeline") == "stack"


def load_stack_pipeline(data: Any, registry: Registry, source: str, base_dir: Path) -> ResolvedStackPipeline:
    """Validate stack spec ``data`` against the installed plugins; errors name the field."""
    spec = validate(StackPipelineSpec, data, source)
    stages: dict[str, tuple[PluginSpec, PluginConfig]] = {}
    for key in spec.stages:
        if key not in STACK_STAGES:
            close = difflib.get_close_matches(key, list(STACK_STAGES), n=1)
            raise SpecError(f"{source}: stages.{key}: unknown stage",
                            (f"did you mean '{close[0]}'? " if close else "") + f"stages: {', '.join(STACK_STAGES)}")
    for key, (kind, default) in STACK_STAGES.items():
        block = dict(spec.stages.get(key) or {"plugin": default})
        if "plugin" not in block:
            raise SpecError(f"{source}: stages.{key}: expected {{plugin: NAME, ...config}}", f"name one of: {', '.join(registry.names(kind))}")
        try:
            plugin = registry.get(kind, str(block.pop("plugin")))
        except UnknownPluginError as exc:
            raise UnknownPluginError(f"{source}: stages.{key}.plugin: {exc.message}", exc.hint) from exc
        stages[key] = (plugin, validate(plugin.config, block, source, f"run `caster plugins show {plugin.name}` to see its fields",
                                        ("stages", key)))
    for where, kind, name, block in (("domain", Kind.DOMAIN, spec.domain, None),
                                     ("skills.temporal_segmenter", Kind.TEMPORAL_SEGMENTER, spec.skills.temporal_segmenter, None),
                                     ("skills.segmenter", Kind.SEGMENTER, spec.skills.segmenter, None),
                                     ("skills.sampler", Kind.SKILL_SAMPLER, spec.skills.sampler.plugin, spec.skills.sampler),
                                     ("skills.effect_model", Kind.EFFECT_MODEL, spec.skills.effect_model.plugin, spec.skills.effect_model)):
        try:
            plugin = registry.get(kind, name)
        except UnknownPluginError as exc:
            raise UnknownPluginError(f"{source}: {where}: {exc.message}", exc.hint) from exc
        if block is not None:
            validate(plugin.config, {k: v for k, v in block.model_dump().items() if k != "plugin"}, source,
                     f"run `caster plugins show {plugin.name}` to see its fields", tuple(where.split(".")))
    overlap = sorted(set(spec.demos.seeds) & set(spec.bench.seeds))
    if overlap:
        raise SpecError(f"{source}: bench.seeds: {overlap} are demonstration seeds too",
                        "trial layouts must be new to the skills: choose seeds no demonstration uses")
    base = base_dir.resolve()
    if spec.skills.folder is not None and not spec.skills.folder.is_absolute():
        spec = spec.model_copy(update={"skills": spec.skills.model_copy(update={"folder": base / spec.skills.folder})})
    return ResolvedStackPipeline(spec, stages, base)


def read_spec(path: Path, overrides: Iterable[str]) -> Any:
    """The spec file's data with ``--set`` overrides applied."""
    from caster_core.pipeline.spec import apply_overrides

    return apply_overrides(load_yaml(path), overrides)


def run_stack_pipeline(resolved: ResolvedStackPipeline, registry: Registry, out: Path, *, resume: bool = False,
                       echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Record, learn and bench (module docstring) into ``out``; returns the bench summary."""
    from caster_core.demo_recording import record_demos
    from caster_core.skill_training import SKILLS_FILE, load_skills, train_skills
    from caster_core.stack import run_bench, run_trial

    spec = resolved.spec
    spec_file = out / "spec.yaml"
    data = resolved.to_data()
    if spec_file.is_file():
        if not resume:
            raise BadInputError(f"{out} already holds a run", "pass --resume to continue it, or choose another --out")
        if yaml.safe_load(spec_file.read_text()) != data:
            raise BadInputError(f"--resume: {out} was run with another spec", "resume with the same spec and --set values, or choose another --out")
    elif out.exists() and any(out.iterdir()):
        raise BadInputError(f"{out} is not empty and holds no run", "choose an empty or new --out")
    out.mkdir(parents=True, exist_ok=True)
    spec_file.write_text(yaml.safe_dump(data, sort_keys=False))
    skills_dir = spec.skills.folder
    if skills_dir is None:
        skills_dir = out / "skills"
        if not (skills_dir / SKILLS_FILE).is_file():
            echo(f"recording {len(spec.demos.seeds)} demonstrations of {spec.domain}")
            recorded = record_demos(registry, spec.domain, spec.demos.seeds, out / "demos", variant=spec.demos.variant,
                                    simulator=resolved.stages["simulator"][0].name, stride=spec.demos.stride, echo=echo)
            if recorded["failed"]:
                raise BadInputError(f"demos: seeds {recorded['failed']} failed in the twin", "drop those seeds from demos.seeds")
            echo("learning skills")
            blocks = {k: getattr(spec.skills, k).model_dump() for k in ("sampler", "effect_model")}
            train_skills(registry, out / "demos", skills_dir, temporal_segmenter=spec.skills.temporal_segmenter,
                         segmenter=spec.skills.segmenter, sampler=blocks["sampler"].pop("plugin"),
                         effect_model=blocks["effect_model"].pop("plugin"), sampler_config=blocks["sampler"],
                         effect_config=blocks["effect_model"], horizon=spec.skills.horizon, seed=spec.skills.seed, echo=echo)
    stage = {k: p.create(c) for k, (p, c) in resolved.stages.items()}
    config = {"skills": str(skills_dir), "domain": spec.domain, "variants": spec.bench.variants, "seeds": spec.bench.seeds,
              "method": spec.bench.method, "plugins": {k: p.name for k, (p, _) in resolved.stages.items()},
              "settings": {k: c.model_dump(mode="json") for k, (_, c) in resolved.stages.items()}, **({"replan": spec.bench.replan} if spec.bench.replan != "off" else {})}

    def make_trial() -> Callable[[int, str, Path, bool], dict[str, Any]]:
        record, sampler, effects = load_skills(registry, skills_dir)
        domain = registry.create(Kind.DOMAIN, spec.domain)
        unknown = [v for v in spec.bench.variants if v not in domain.variants()]
        if unknown:
            raise BadInputError(f"bench.variants: {spec.domain} has no variant {unknown}", f"its variants: {', '.join(domain.variants())}")
        segmenter = registry.create(Kind.SEGMENTER, record["plugins"]["segmenter"])
        trial_goal = getattr(domain, "trial_goal", None) or (lambda seed, variant: domain.demonstration_goal(seed, variant))

        def trial(seed: int, variant: str, folder: Path, video: bool) -> dict[str, Any]:
            goal = trial_goal(seed, variant)
            return run_trial(domain.task(seed, variant, goal), goal, twin=stage["simulator"], segmenter=segmenter, record=record,
                             sampler=sampler, effects=effects, planner=stage["planner"], proposer=stage["skeleton_proposer"],
                             transit=stage["transit_planner"], seed=seed, out=folder, video=video,
                             symbols=getattr(domain, "symbols", None), replan=spec.bench.replan)

        return trial

    summary = run_bench(config, make_trial, out / "bench", resume=True, videos=spec.bench.videos, echo=echo)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary
