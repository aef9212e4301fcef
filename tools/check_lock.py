"""Check that the installed third-party distributions are the ones a lock file pins.

    python tools/check_lock.py requirements/full.txt

Prints one line per difference (a pinned distribution missing or at another version, or a
third-party distribution installed that the lock does not list) and exits 1 when there is
any, 0 when the environment is the lock's. First-party packages (those the lock leaves out
as ``# caster-...`` comments) and the installer itself (pip, setuptools, wheel, unless
pinned) are not compared. The last line is a JSON object of the figures.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from importlib import metadata
from pathlib import Path

PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")
INSTALLERS = {"pip", "setuptools", "wheel"}


def canonical(name: str) -> str:
    """A distribution name as the package index compares it (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def read_pins(text: str) -> dict[str, str]:
    """``{canonical name: version}`` of every ``name==version`` line of a lock's text."""
    pins = {}
    for line in text.splitlines():
        match = PIN.match(line.strip())
        if match:
            pins[canonical(match.group(1))] = match.group(2)
    return pins


def first_party(text: str) -> set[str]:
    """The names a lock leaves out as first-party: its ``# caster-...`` comment lines."""
    return {canonical(m.group(1)) for m in re.finditer(r"^#\s*(caster[A-Za-z0-9._-]*)\s*$", text, re.MULTILINE)}


def installed() -> dict[str, str]:
    """``{canonical name: version}`` of the distributions of this interpreter's environment."""
    return {canonical(d.metadata["Name"]): d.version for d in metadata.distributions() if d.metadata["Name"]}


def differences(pins: dict[str, str], have: dict[str, str], ignore: set[str]) -> list[str]:
    """One message per way ``have`` departs from ``pins`` (names in ``ignore`` not compared)."""
    out = []
    for name, version in sorted(pins.items()):
        if name not in have:
            out.append(f"{name}: the lock pins {version}, not installed")
        elif have[name] != version:
            out.append(f"{name}: the lock pins {version}, installed {have[name]}")
    for name in sorted(set(have) - set(pins) - ignore - INSTALLERS):
        out.append(f"{name}: installed {have[name]}, not in the lock")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("lock", type=Path, help="a lock file, e.g. requirements/light.txt")
    args = parser.parse_args(argv)
    text = args.lock.read_text()
    pins = read_pins(text)
    found = differences(pins, installed(), first_party(text))
    for line in found:
        print(line)
    print(json.dumps({"lock": str(args.lock), "pinned": len(pins), "differences": len(found)}))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
