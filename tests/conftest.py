"""Shared test helpers: an installed-looking distribution made on the fly, and the registry of
the installed plugins plus the fakes that the optimizer-stage and bench tests run on."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest


def make_distribution(root: Path, name: str, entry_points: dict[str, dict[str, str]], modules: dict[str, str]) -> Path:
    """A distribution ``name`` under ``root`` that importlib.metadata finds when ``root`` is on
    sys.path: a ``.dist-info`` folder with entry points, and the given module sources."""
    dist_info = root / f"{name.replace('-', '_')}-0.0.1.dist-info"
    dist_info.mkdir(parents=True)
    (dist_info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.0.1\n")
    lines = []
    for group, points in entry_points.items():
        lines.append(f"[{group}]")
        lines += [f"{point} = {target}" for point, target in points.items()]
    (dist_info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    for module, source in modules.items():
        (root / f"{module}.py").write_text(textwrap.dedent(source))
    return root


def run_caster(*args: str, extra_path: Path | None = None, env: dict[str, str] | None = None, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run the ``caster`` CLI in a subprocess, optionally with ``extra_path`` on PYTHONPATH."""
    full_env = {k: v for k, v in os.environ.items() if k != "CASTER_DEBUG"} | (env or {})
    if extra_path is not None:
        full_env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(extra_path), full_env.get("PYTHONPATH", "")]))
    return subprocess.run(
        [sys.executable, "-c", "from caster_core.cli.main import entry_point; entry_point()", *args],
        capture_output=True, text=True, env=full_env, cwd=cwd, timeout=120,
    )


@pytest.fixture
def broken_distribution(tmp_path: Path) -> Path:
    """A distribution 'caster-broken-demo' whose optimizer 'exploding' raises on import."""
    return make_distribution(
        tmp_path / "site",
        "caster-broken-demo",
        {"caster.optimizers": {"exploding": "caster_broken_demo:SPEC"}},
        {"caster_broken_demo": 'raise RuntimeError("this plugin is broken on purpose")\n'},
    )


@pytest.fixture(scope="session")
def twin_registry():  # noqa: ANN201 - a caster_core.registry.Registry
    """Installed plugins plus the fakes; skips when the real twin or optimizers are missing."""
    from caster_core.registry import Registry
    from caster_core.testing.fakes import fake_specs

    registry = Registry.discover().merged(Registry.from_specs(fake_specs()))
    for kind, name in (("simulator", "mujoco"), ("optimizer", "cem"), ("optimizer", "replay")):
        if name not in registry.names(kind):
            pytest.skip(f"needs the {kind} plugin '{name}' (the light set-up of the README installs it)")
    return registry
