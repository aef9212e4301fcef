"""Build the light set-up with the newest versions its pyproject ranges allow, run the
default tests there and print how that set-up differs from the lock.

    python tools/drift.py [--venv /tmp/caster-drift] [--keep] [-- PYTEST_ARGS...]

A fresh virtual environment gets every first-party package of requirements/light.in,
editable, with ``pip install --upgrade --upgrade-strategy eager --no-cache-dir`` (the newest
releases the ranges in the pyproject files admit, not the lock's), then ``python -m pytest``
runs in the checkout. Prints the versions that differ from requirements/light.txt, then, as
its last line, one JSON object: ``tests_passed``, ``pytest_summary``, ``changed`` (``{name:
[locked, newest]}``), ``install_s``, ``tests_s``. Exits 1 when the install or a test fails,
0 when the newest versions pass: a green run says the ranges are safe to move the lock to
(after re-measuring the figures the moved pins affect, CONTRIBUTING.md).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from check_lock import INSTALLERS, read_pins  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def run(command: list[str], **kwargs) -> subprocess.CompletedProcess[str]:
    print("+ " + " ".join(command), flush=True)
    return subprocess.run(command, text=True, **kwargs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--venv", type=Path, default=Path("/tmp/caster-drift"), help="where to build the environment")
    parser.add_argument("--keep", action="store_true", help="keep the environment afterwards")
    parser.add_argument("pytest_args", nargs="*", help="after --: arguments for pytest (default: the README's run)")
    args = parser.parse_args(argv)
    if args.venv.exists():
        shutil.rmtree(args.venv)
    python = str(args.venv / "bin" / "python")
    started = time.perf_counter()
    run([sys.executable, "-m", "venv", str(args.venv)], check=True)
    env = {**os.environ, "PIP_NO_CACHE_DIR": "1"}
    installed = run([python, "-m", "pip", "install", "--quiet", "--upgrade", "--upgrade-strategy", "eager",
                     "-r", str(ROOT / "requirements" / "light.in")], cwd=ROOT, env=env).returncode == 0
    install_s = time.perf_counter() - started
    freeze = run([python, "-m", "pip", "freeze", "--exclude-editable"], cwd=ROOT, capture_output=True).stdout
    newest = read_pins(freeze)
    locked = read_pins((ROOT / "requirements" / "light.txt").read_text())
    changed = {name: [locked.get(name), version] for name, version in sorted(newest.items())
               if locked.get(name) != version and name not in INSTALLERS}
    for name, (old, new) in changed.items():
        print(f"{name}: lock {old or '-'} -> newest {new}")
    passed, summary, tests_s = False, "not run: the install failed", 0.0
    if installed:
        t0 = time.perf_counter()
        tests = run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args.pytest_args], cwd=ROOT,
                    env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}, capture_output=True)
        tests_s = time.perf_counter() - t0
        lines = [line for line in tests.stdout.splitlines() if line.strip()]
        print("\n".join(line for line in lines if line.startswith(("FAILED", "ERROR"))))
        summary = lines[-1].strip("= ") if lines else tests.stderr.strip()[-300:]
        passed = tests.returncode == 0
    if not args.keep:
        shutil.rmtree(args.venv, ignore_errors=True)
    print(json.dumps({"tests_passed": passed, "pytest_summary": summary, "changed": changed,
                      "install_s": round(install_s, 1), "tests_s": round(tests_s, 1)}))
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
