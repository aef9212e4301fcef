"""Run the ``caster`` CLI as a machine without some packages would: for testing that a plugin
whose extra is missing is listed as not installed, names the pip command, and breaks nothing else.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from collections.abc import Iterable
from pathlib import Path

__all__ = ["caster_without"]

_SCRIPT = textwrap.dedent(
    """
    import importlib.abc, importlib.metadata as md, json, sys
    HIDDEN = set(json.loads(sys.argv[1]))
    WATCH = json.loads(sys.argv[2])
    real = md.distribution

    def distribution(name):
        if name.lower().replace("_", "-") in HIDDEN:
            raise md.PackageNotFoundError(name)
        return real(name)

    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in HIDDEN:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    md.distribution = distribution
    sys.meta_path.insert(0, Block())
    from caster_core.cli.main import main
    code = main(sys.argv[3:])
    if WATCH:
        print("HEAVY", [m for m in WATCH if m in sys.modules])
    sys.exit(code)
    """
)


def caster_without(hidden: Iterable[str], *args: str, cwd: Path | None = None, watch: Iterable[str] = (),
                   timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    """``caster ARGS`` in a subprocess where the distributions and modules ``hidden`` (import
    names, e.g. ``torch``) are not there. With ``watch``, stdout ends with a line ``HEAVY [...]``
    naming those of the ``watch`` modules that got imported anyway."""
    import json

    return subprocess.run([sys.executable, "-c", _SCRIPT, json.dumps(sorted(hidden)), json.dumps(list(watch)), *args],
                          capture_output=True, text=True, cwd=cwd, timeout=timeout_s)
