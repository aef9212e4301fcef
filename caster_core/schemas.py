"""JSON Schemas of the pipeline, task and scene formats (what ``caster pipeline schema`` writes)."""

from __future__ import annotations

from typing import Any

from caster_core.pipeline.spec import pipeline_model
from caster_core.registry import Registry
from caster_core.specs import SceneSpec, TaskSpec

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def _schema(model: Any, title: str, description: str) -> dict[str, Any]:
    schema = model.model_json_schema()
    return {"$schema": SCHEMA_DIALECT, "title": title, "description": description, **{k: v for k, v in schema.items() if k not in ("title", "description")}}


def generate_schemas(registry: Registry) -> dict[str, dict[str, Any]]:
    """File name -> schema; the pipeline schema knows the plugins of ``registry``."""
    return {
        "pipeline.schema.json": _schema(
            pipeline_model(registry), "caster pipeline",
            "A caster pipeline spec: the task, the clock, the seeds, and one plugin block per stage.",
        ),
        "task.schema.json": _schema(TaskSpec, "caster task", "A task: words, a scene, object roles and how success is judged."),
        "scene.schema.json": _schema(SceneSpec, "caster scene", "A tabletop scene in the world frame W (the robot base frame)."),
    }
