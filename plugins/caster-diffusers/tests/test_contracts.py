"""The VideoGenerator contract suite against every diffusers generator, each on its tiny random
pipeline (built in code, saved with save_pretrained, loaded from that folder on the CPU)."""

from __future__ import annotations

import pytest

pytest.importorskip("diffusers", reason="needs caster-diffusers[models]: the full set-up (requirements/full.txt)")
pytest.importorskip("torch", reason="needs caster-diffusers[models]: the full set-up (requirements/full.txt)")

from caster_core.testing import parametrize_with_contracts  # noqa: E402
from caster_diffusers.specs import COGVIDEOX, HUNYUANVIDEO15, LTX, LTX2, WAN22  # noqa: E402

# The same suite as `caster plugins check --all`, which CI (.ci/run) runs for every installed plugin: slow here, so
# the default run does not run it twice.
pytestmark = pytest.mark.slow


@parametrize_with_contracts(HUNYUANVIDEO15)
def test_hunyuanvideo15_contract(contract) -> None:
    contract()


@parametrize_with_contracts(WAN22)
def test_wan22_contract(contract) -> None:
    contract()


@parametrize_with_contracts(LTX2)
def test_ltx2_contract(contract) -> None:
    contract()


@parametrize_with_contracts(LTX)
def test_ltx_contract(contract) -> None:
    contract()


@parametrize_with_contracts(COGVIDEOX)
def test_cogvideox_contract(contract) -> None:
    contract()
