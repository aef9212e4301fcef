"""The reference pages stay true to the code: docs/cli.md names every command and option the
`caster` app has, the stage blocks on the pages validate against the plugins they name, and
relative links point at files that exist."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
import typer
import yaml

from caster_core.cli.main import build_app
from caster_core.pipeline.spec import STAGE_KEYS, resolve
from caster_core.registry import Registry
from caster_core.testing.fakes import fake_specs

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
EXAMPLE = DOCS / "examples" / "caster-motion-validator"
PAGES = [
    DOCS / "concepts.md",
    DOCS / "cli.md",
    DOCS / "write-a-plugin.md",
    *(DOCS / "interfaces" / f"{name}.md" for name in (
        "README", "validator", "depth_estimator", "segmenter", "tracker", "feature_extractor",
        "simulator", "twin_builder", "relation_proposer", "task_suite", "executor", "temporal_segmenter",
        "skill_sampler", "effect_model", "skeleton_proposer", "transit_planner", "planner", "policy",
    )),
]
FENCE = re.compile(r"^```([^\n]*)\n(.*?)^```[ \t]*$", re.S | re.M)
LINK = re.compile(r"\]\(([^)#\s]+)(#[^)\s]*)?\)")


def commands(command: Any, path: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], Any]]:
    """Every command of the (typer) command tree with its path of names."""
    found = [(path, command)]
    if hasattr(command, "commands"):
        for name, sub in sorted(command.commands.items()):
            found += commands(sub, (*path, name))
    return found


def test_cli_page_names_every_command_and_option() -> None:
    text = (DOCS / "cli.md").read_text(encoding="utf-8")
    root = typer.main.get_command(build_app())
    for path, command in commands(root):
        title = " ".join(("caster", *path))
        assert f"`{title}`" in text, f"docs/cli.md has no section for `{title}`"
        summary = (command.help or "").strip().splitlines()[0] if command.help else ""
        assert summary.split(".")[0] in text, f"docs/cli.md does not show the help of `{title}`: {summary}"
        for param in command.params:
            if param.param_type_name == "option":
                for flag in (*param.opts, *param.secondary_opts):
                    assert flag in text, f"docs/cli.md does not mention {flag} of `{title}`"


def registry_for_docs(monkeypatch: pytest.MonkeyPatch) -> Registry:
    monkeypatch.syspath_prepend(str(EXAMPLE))
    from caster_motion_validator.specs import MOTION

    return Registry.discover().merged(Registry.from_specs([*fake_specs(), MOTION]))


def stage_blocks() -> list[tuple[str, str]]:
    blocks = []
    for page in PAGES:
        for lang, body in FENCE.findall(page.read_text(encoding="utf-8")):
            if lang.strip() == "yaml" and re.search(r"^stages:", body, re.M):
                blocks.append((page.relative_to(ROOT).as_posix(), body))
    return blocks


@pytest.mark.parametrize("page, block", stage_blocks(), ids=[f"{p}:{i}" for i, (p, _) in enumerate(stage_blocks())])
def test_stage_blocks_validate(page: str, block: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    data = {"name": "docs", "task": "task.yaml", **yaml.safe_load(block)}
    stages = data["stages"]
    assert set(stages) <= set(STAGE_KEYS)
    for key in ("validator", "depth_estimator", "tracker"):  # stages that need a generator
        if key in stages:
            assert "video_generator" in stages, f"{page}: the {key} block needs a video_generator block"
    resolved = resolve(data, registry_for_docs(monkeypatch), source=page, base_dir=tmp_path)
    assert [s.key for s in resolved.stages] == [k for k in STAGE_KEYS if k in stages]


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(DOCS).as_posix() for p in PAGES])
def test_relative_links_resolve(page: Path) -> None:
    for target, _ in LINK.findall(page.read_text(encoding="utf-8")):
        if "://" in target:
            continue
        assert (page.parent / target).exists(), f"{page.relative_to(ROOT)} links to missing {target}"


KIND_PAGES = ("validator", "depth_estimator", "segmenter", "tracker", "feature_extractor", "simulator",
              "twin_builder", "relation_proposer", "task_suite", "executor", "temporal_segmenter",
              "skill_sampler", "effect_model", "skeleton_proposer", "transit_planner", "planner", "policy")


@pytest.mark.parametrize("kind", KIND_PAGES)
def test_kind_page_lists_every_check_of_its_kind(kind: str) -> None:
    from caster_core.testing.contracts import all_checks

    text = (DOCS / "interfaces" / f"{kind}.md").read_text(encoding="utf-8")
    names = [check.name for check in all_checks() if check.kind is not None and check.kind.value == kind]
    assert names, f"no contract checks registered for {kind}"
    missing = [name for name in names if f"`{name}`" not in text]
    assert not missing, f"docs/interfaces/{kind}.md does not list the checks {missing}"
