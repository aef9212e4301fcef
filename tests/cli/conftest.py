"""Shared by the CLI tests: skills learned by the numpy fakes from one recorded mug tree
demonstration, recorded and trained once per session (``caster skills`` and ``caster stack``
both start from them)."""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from caster_core.cli.main import main

SKILL_FAKES = "caster_core.testing.fakes.skills:FAKE_SKILL_SAMPLER,caster_core.testing.fakes.skills:FAKE_EFFECT_MODEL"


@dataclass(frozen=True)
class LearnedSkills:
    demos: Path
    skills: Path
    train_summary: dict[str, Any]
    """The JSON line ``caster skills train`` printed last."""


@pytest.fixture(scope="session")
def mug_tree_skills(tmp_path_factory: pytest.TempPathFactory) -> LearnedSkills:
    """``caster demos record mug_tree --seeds 2 --stride 8``, then ``caster skills train`` with
    the fake sampler and effect model. The tests read these folders and write elsewhere."""
    pytest.importorskip("mujoco")
    pytest.importorskip("caster_tasks")
    root = tmp_path_factory.mktemp("mug_tree_skills")
    demos, skills = root / "demos", root / "skills"
    printed = io.StringIO()
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("CASTER_PLUGINS", SKILL_FAKES)
        assert main(["demos", "record", "mug_tree", "--seeds", "2", "--out", str(demos), "--stride", "8"]) == 0
        with contextlib.redirect_stdout(printed):
            assert main(["skills", "train", str(demos), "--out", str(skills), "--sampler", "fake_skill_sampler",
                         "--effect-model", "fake_effect_model"]) == 0
    return LearnedSkills(demos, skills, json.loads(printed.getvalue().strip().splitlines()[-1]))
