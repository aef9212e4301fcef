"""docs/write-a-plugin.md shows a complete plugin; its code must be the example distribution
under docs/examples/caster-motion-validator/, and that example must pass its contract checks.

A code block on the page whose first line is ``# file: <path>`` shows the file ``<path>`` of the
example; the rest of the block is that file's exact content.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from caster_core.plugin import Kind
from caster_core.testing import check_plugin, checks_for
from tests.conftest import run_caster

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "write-a-plugin.md"
EXAMPLE = ROOT / "docs" / "examples" / "caster-motion-validator"
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)
TAG = re.compile(r"# file: (\S+)\n")
SKIP_PARTS = ("__pycache__", ".pytest_cache", "build", "dist")


def tagged_blocks() -> dict[str, str]:
    """File path -> the code shown for it on the page."""
    blocks: dict[str, str] = {}
    for body in FENCE.findall(PAGE.read_text(encoding="utf-8")):
        match = TAG.match(body)
        if match:
            assert match.group(1) not in blocks, f"{match.group(1)} is shown twice on the page"
            blocks[match.group(1)] = body[match.end():]
    return blocks


def example_files() -> list[str]:
    """The example's source files, relative to its folder."""
    return sorted(
        path.relative_to(EXAMPLE).as_posix()
        for path in EXAMPLE.rglob("*")
        if path.is_file()
        and not any(part in SKIP_PARTS or part.endswith(".egg-info") for part in path.relative_to(EXAMPLE).parts)
        and path.suffix in (".py", ".toml")
    )


def test_the_page_shows_every_file_of_the_example() -> None:
    assert sorted(tagged_blocks()) == example_files()


@pytest.mark.parametrize("name", example_files())
def test_each_block_is_the_file(name: str) -> None:
    shown = tagged_blocks().get(name)
    assert shown is not None, f"docs/write-a-plugin.md has no block tagged '# file: {name}'"
    assert shown == (EXAMPLE / name).read_text(encoding="utf-8"), f"the block for {name} differs from the file"


def test_the_example_passes_its_contract_checks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLE))
    from caster_motion_validator.specs import MOTION

    assert MOTION.kind is Kind.VALIDATOR
    report = check_plugin(MOTION)
    assert report.passed, [(r.check, r.message) for r in report.failed]
    assert [r.check for r in report.results] == [c.name for c in checks_for(MOTION)]
    assert {"common.config_round_trips", "common.implements_protocol"} <= {r.check for r in report.results}


def test_the_example_passes_its_own_tests(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(EXAMPLE), os.environ.get("PYTHONPATH")])),
           "PYTHONDONTWRITEBYTECODE": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", str(tmp_path), str(EXAMPLE / "tests")],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_caster_plugins_check_finds_it_through_its_entry_point(tmp_path: Path) -> None:
    """What `pip install` of the example gives, without installing: the package and a
    .dist-info whose entry points are those of the example's pyproject.toml."""
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    site = tmp_path / "site"
    shutil.copytree(EXAMPLE / "caster_motion_validator", site / "caster_motion_validator")
    dist_info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    dist_info.mkdir()
    (dist_info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    lines = []
    for group, points in project["entry-points"].items():
        lines += [f"[{group}]", *(f"{name} = {target}" for name, target in points.items())]
    (dist_info / "entry_points.txt").write_text("\n".join(lines) + "\n")

    checked = run_caster("plugins", "check", "motion", extra_path=site, env={"PYTHONDONTWRITEBYTECODE": "1"})
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert checked.stdout.startswith("validator/motion (caster-motion-validator 0.1.0)"), checked.stdout
    assert "checks passed" in checked.stdout
