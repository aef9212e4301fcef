"""What software and machine produced a result: the versions of caster-core and the engines it
runs on, the CPU, the thread settings and ``MUJOCO_GL``. ``caster --version`` prints them and
every run's ``manifest.json`` records them (``environment``), so two runs can be compared knowing
what produced them. Versions are read from the installed distributions' metadata; nothing is
imported just to read its version."""

from __future__ import annotations

import os
import platform
import re
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

import caster_core

ENGINES: tuple[str, ...] = ("caster-core", "mujoco", "pybullet", "pin", "numpy", "opencv-python-headless", "torch")
"""The distributions whose versions matter to a result, in the order they are reported."""

ALTERNATIVES: dict[str, tuple[str, ...]] = {
    "opencv-python-headless": ("opencv-python-headless", "opencv-python", "opencv-contrib-python"),
}
"""Distributions that provide the same module (``cv2``): the first installed one is reported."""

OPTIONAL: frozenset[str] = frozenset({"torch"})
"""Engines listed only when installed."""

TESTED_RANGES: dict[str, tuple[str, str]] = {
    "mujoco": ("4.0.1", "4.3"),
    "pybullet": ("3.2.7", "3.3"),
    "pin": ("4.1", "4.2"),
    "numpy": ("2.4", "2.5"),
}
"""Engine versions the project is tested with, ``(lowest, highest_exclusive)``: the locks' pins
(requirements/*.txt) and the newest releases ``tools/drift.py`` passed with (mujoco 4.2.0 on
2026-12-20; docs/reproducibility.md). Move a range only with the figures re-measured."""

THREAD_VARIABLES: tuple[str, ...] = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")

_WARNED: set[str] = set()  # the untested-version messages already logged by this process


def _installed_version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def engine_versions() -> dict[str, str | None]:
    """``{distribution: version}`` for :data:`ENGINES`; ``None`` for one not installed, and the
    :data:`OPTIONAL` ones left out when not installed. caster-core is the imported package's
    ``__version__`` (the code that runs, also when it is not installed)."""
    versions: dict[str, str | None] = {"caster-core": caster_core.__version__}
    for engine in ENGINES[1:]:
        found = next(((name, v) for name in ALTERNATIVES.get(engine, (engine,)) if (v := _installed_version(name))), None)
        if found is not None:
            versions[found[0]] = found[1]
        elif engine not in OPTIONAL:
            versions[engine] = None
    return versions


def release_tuple(version: str) -> tuple[int, ...]:
    """The numeric release part of ``version`` with trailing zeros dropped, so that ``"4.3"`` and
    ``"4.3.0"`` compare equal: ``"2.13.1+cpu"`` -> ``(2, 13, 1)``. Pre-release and local tags are
    ignored (``"4.3.0rc1"`` counts as ``4.3.0``); a string without a number is a ``ValueError``."""
    match = re.match(r"\s*v?(\d+(?:\.\d+)*)", version)
    if match is None:
        raise ValueError(f"not a version: {version!r}")
    parts = [int(p) for p in match.group(1).split(".")]
    while len(parts) > 1 and parts[-1] == 0:
        parts.pop()
    return tuple(parts)


def tested_range_text(distribution: str) -> str:
    """The tested range of ``distribution`` as ``>=LOW,<HIGH``."""
    low, high = TESTED_RANGES[distribution]
    return f">={low},<{high}"


def _untested(versions: Mapping[str, str | None]) -> dict[str, str]:
    """``{distribution: message}`` for the installed engines outside their tested range."""
    untested = {}
    for name, version in versions.items():
        if version is None or name not in TESTED_RANGES:
            continue
        low, high = TESTED_RANGES[name]
        try:
            inside = release_tuple(low) <= release_tuple(version) < release_tuple(high)
        except ValueError:  # a version string that cannot be read is not a tested one
            inside = False
        if not inside:
            untested[name] = (f"{name} {version} is outside the tested range {tested_range_text(name)}; "
                              "physics results may differ from the documented figures")
    return untested


def untested_versions(versions: Mapping[str, str | None]) -> list[str]:
    """One message per installed engine of ``versions`` outside its :data:`TESTED_RANGES`
    (absent ones and ones without a range are not checked)."""
    return list(_untested(versions).values())


def warn_untested(logger: Any, versions: Mapping[str, str | None] | None = None) -> list[str]:
    """Log a warning with ``logger`` for each untested engine version (default: the installed
    ones), each message once per process; returns the messages logged by this call."""
    logged = []
    for name, message in _untested(engine_versions() if versions is None else versions).items():
        if message not in _WARNED:
            _WARNED.add(message)
            logger.warning(message, distribution=name, tested_range=tested_range_text(name))
            logged.append(message)
    return logged


def cpu_model() -> str:
    """The CPU's model name: ``model name`` of ``/proc/cpuinfo`` on Linux, else what ``platform``
    knows (the processor, or the machine type such as ``x86_64``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def environment_report() -> dict[str, Any]:
    """The JSON-ready record of what produces a result: ``versions`` (:func:`engine_versions`),
    ``python``, ``platform``, ``cpu_model``, ``cpu_count`` (logical CPUs), ``threads`` (the
    thread-count variables, ``None`` when unset) and ``mujoco_gl`` (``MUJOCO_GL``, ``None`` when
    unset)."""
    return {
        "versions": engine_versions(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "threads": {name: os.environ.get(name) for name in THREAD_VARIABLES},
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
    }


def version_lines(versions: Mapping[str, str | None] | None = None) -> list[str]:
    """What ``caster --version`` prints: ``name version`` per engine (caster-core first; ``name
    not installed`` for an absent one), then ``python X.Y.Z``."""
    versions = engine_versions() if versions is None else versions
    lines = [f"{name} {version}" if version is not None else f"{name} not installed" for name, version in versions.items()]
    return [*lines, f"python {platform.python_version()}"]
