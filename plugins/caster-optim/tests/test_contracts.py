"""Each optimizer of caster-optim passes the optimizer contract with its default config."""

from __future__ import annotations

import subprocess
import sys

import pytest

from caster_core.registry import Registry
from caster_core.testing import parametrize_with_contracts
from caster_optim.specs import CEM, MPPI, REPLAY


@parametrize_with_contracts(CEM)
def test_cem_contract(contract) -> None:
    contract()


@parametrize_with_contracts(MPPI)
def test_mppi_contract(contract) -> None:
    contract()


@parametrize_with_contracts(REPLAY)
def test_replay_contract(contract) -> None:
    contract()


@pytest.mark.parametrize("name", ["cem", "mppi", "replay"])
def test_installed_entry_points_load(name: str) -> None:
    entry = Registry.discover().find(name, "optimizer")
    assert entry.ok, entry.error
    assert entry.distribution == "caster-optim"
    assert entry.spec is {"cem": CEM, "mppi": MPPI, "replay": REPLAY}[name]


def test_specs_import_no_optimizer_module() -> None:
    code = (
        "import sys, caster_optim.specs\n"
        "loaded = [m for m in ('caster_optim.cem', 'caster_optim.mppi', 'caster_optim.replay') if m in sys.modules]\n"
        "assert not loaded, loaded\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
