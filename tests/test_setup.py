"""The set-ups of the README: the locks, the check that an environment is a lock's, the CPU torch."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_tool(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


check_lock = load_tool("check_lock")

LOCK = """\
numpy==2.4.6 \\
    --hash=sha256:00
opencv_python-headless==5.1.0.95 \\
    --hash=sha256:11
    # via caster-core

# The following packages were excluded from the output:
# caster-core
# caster-mujoco
"""


def test_a_lock_is_read_as_exact_pins_with_its_first_party_packages_left_out():
    assert check_lock.read_pins(LOCK) == {"numpy": "2.4.6", "opencv-python-headless": "5.1.0.95"}
    assert check_lock.first_party(LOCK) == {"caster-core", "caster-mujoco"}


def test_every_departure_from_the_lock_is_named():
    pins = check_lock.read_pins(LOCK)
    same = {"numpy": "2.4.6", "opencv-python-headless": "5.1.0.95", "caster-core": "0.1.0", "pip": "26.3.1"}
    assert check_lock.differences(pins, same, check_lock.first_party(LOCK)) == []
    other = {"numpy": "2.5.0", "extra-thing": "1.0"}
    found = check_lock.differences(pins, other, set())
    assert found == ["numpy: the lock pins 2.4.6, installed 2.5.0",
                     "opencv-python-headless: the lock pins 5.1.0.95, not installed",
                     "extra-thing: installed 1.0, not in the lock"]


@pytest.mark.parametrize("lock", ["light", "full"])
def test_the_locks_pin_every_package_with_hashes_and_no_first_party_one(lock):
    text = (ROOT / "requirements" / f"{lock}.txt").read_text()
    pins = check_lock.read_pins(text)
    assert {"mujoco", "numpy", "pin", "pybullet", "opencv-python-headless"} <= set(pins)
    assert ("torch" in pins) == (lock == "full")
    assert text.count("==") == len(pins) and text.count("--hash=sha256:") >= len(pins)
    assert not any(name.startswith("caster") for name in pins)
    first_party = {p.parent.name for p in (ROOT / "plugins").glob("*/pyproject.toml")} | {"caster-core"}
    assert check_lock.first_party(text) == first_party  # every first-party package left to the editable install


def test_torch_in_the_full_set_up_is_the_cpu_build():
    torch = pytest.importorskip("torch", reason="the full set-up installs torch (requirements/full.txt)")
    assert torch.version.cuda is None


drift = load_tool("drift")


@pytest.mark.parametrize("pytest_rc, install_rc, expected", [(0, 0, 0), (1, 0, 1), (0, 1, 1)])
def test_the_drift_check_fails_when_the_install_or_a_test_fails(monkeypatch, tmp_path, capsys, pytest_rc, install_rc, expected):
    """The drift script's verdict, with its commands answered here instead of run: a fresh
    venv, the newest install, the freeze (mujoco moved on), pytest."""
    def fake_run(command, **kwargs):
        if "freeze" in command:
            return subprocess.CompletedProcess(command, 0, stdout="mujoco==9.9.9\nnumpy==2.4.6\n", stderr="")
        if "pytest" in command:
            return subprocess.CompletedProcess(command, pytest_rc, stdout="1 passed in 0.1s\n", stderr="")
        if "install" in command:
            return subprocess.CompletedProcess(command, install_rc)
        (tmp_path / "venv").mkdir(exist_ok=True)
        return subprocess.CompletedProcess(command, 0)

    monkeypatch.setattr(drift, "run", fake_run)
    assert drift.main(["--venv", str(tmp_path / "venv")]) == expected
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["changed"]["mujoco"] == ["4.0.1", "9.9.9"] and "numpy" not in report["changed"]
    assert report["tests_passed"] is (expected == 0)
    assert not (tmp_path / "venv").exists()  # removed afterwards unless --keep
