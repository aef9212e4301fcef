"""The committed JSON Schemas in schemas/ must match what `caster pipeline schema` generates."""

import json
import tomllib
from pathlib import Path

import jsonschema
import yaml

from caster_core.pipeline.rundir import json_dumps
from caster_core.registry import Registry
from caster_core.schemas import generate_schemas
from caster_core.testing.fixtures import tiny_task

ROOT = Path(__file__).resolve().parents[1]


def first_party_registry() -> Registry:
    """Installed plugins from this repository only, so a user's extra plugins do not matter."""
    names = {"caster-core"} | {
        tomllib.loads(p.read_text())["project"]["name"] for p in ROOT.glob("plugins/*/pyproject.toml")
    }
    return Registry([e for e in Registry.discover().entries() if e.distribution in names])


def test_committed_schemas_are_current():
    for name, schema in generate_schemas(first_party_registry()).items():
        committed = ROOT / "schemas" / name
        assert committed.is_file(), f"schemas/{name} is missing: run `caster pipeline schema --out schemas`"
        assert committed.read_text() == json_dumps(schema), (
            f"schemas/{name} is stale: run `caster pipeline schema --out schemas` and commit the result"
        )


def test_schemas_validate_real_documents():
    schemas = generate_schemas(first_party_registry())
    task = json.loads(tiny_task().model_dump_json())
    jsonschema.validate(task, schemas["task.schema.json"])
    jsonschema.validate(task["scene"], schemas["scene.schema.json"])
    pipeline = yaml.safe_load("""
        name: demo
        task: task.yaml
        stages:
          video_generator: {plugin: files, pattern: "videos/seed_{seed:03d}.mp4"}
    """)
    jsonschema.validate(pipeline, schemas["pipeline.schema.json"])
