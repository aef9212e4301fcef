"""Configs and plugin specs of caster-optim. Imports nothing heavy: the optimizers are named by
``"module:attribute"`` strings and imported only when built."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from caster_core.plugin import Kind, PluginSpec
from caster_core.specs import PluginConfig

INSTALL_HINT = "pip install -e plugins/caster-optim"

Boundary = Literal["reflect", "clip"]


class GaussianSearchConfig(PluginConfig):
    """Settings shared by the searches that sample a diagonal Gaussian (cem, mppi)."""

    population: int = Field(default=64, ge=2, description="Candidates per iteration (N), the current mean included.")
    iterations: int = Field(default=40, ge=1, description="Iterations (generations) to run.")
    init_std: float = Field(
        default=0.25, gt=0, description="Initial sampling std per dimension, as a fraction of that dimension's bound width."
    )
    momentum: float = Field(
        default=0.3, ge=0, lt=1,
        description="Smoothing a of mean and std: new = (1 - a) * this iteration's statistic + a * old. 0 = no smoothing.",
    )
    min_std: float = Field(
        default=1e-3, ge=0, description="Floor of the sampling std per dimension, as a fraction of the bound width."
    )
    boundary: Boundary = Field(
        default="reflect",
        description=(
            "How samples that fall outside the box are moved in: 'reflect' mirrors them at the face "
            "they crossed (samples stay distinct, no pile-up on a face); 'clip' puts them on the face."
        ),
    )


class CEMConfig(GaussianSearchConfig):
    """Settings of the cross-entropy method."""

    elite_fraction: float = Field(
        default=0.2, gt=0, le=1,
        description="Share of the ranked candidates refitted on: ceil(elite_fraction * population) elites, at least 1.",
    )
    keep_elites: int = Field(
        default=0, ge=0,
        description="Best candidates carried into the next iteration with their known costs (not re-evaluated).",
    )

    @model_validator(mode="after")
    def _keep_fewer_than_population(self) -> CEMConfig:
        if self.keep_elites >= self.population:
            raise ValueError(f"keep_elites ({self.keep_elites}) must be below population ({self.population})")
        return self


class MPPIConfig(GaussianSearchConfig):
    """Settings of the path-integral optimizer."""

    temperature: float = Field(
        default=0.1, gt=0,
        description="Softmax temperature as a fraction of the iteration's ranking-adjusted cost range (dimensionless).",
    )
    update_std: bool = Field(
        default=True, description="Adapt the std to the weighted spread of the samples; false keeps it at init_std."
    )
    momentum: float = Field(
        default=0.1, ge=0, lt=1,
        description="Smoothing a of mean and std: new = (1 - a) * weighted statistic + a * old. 0 = no smoothing.",
    )


class ReplayConfig(PluginConfig):
    """The replay optimizer takes no settings."""


CEM = PluginSpec(
    kind=Kind.OPTIMIZER,
    name="cem",
    factory="caster_optim.cem:CrossEntropyOptimizer",
    config=CEMConfig,
    summary="Cross-entropy method with feasible-first elites over a box-bounded vector.",
    capabilities=frozenset({"search"}),
    install_hint=INSTALL_HINT,
)

MPPI = PluginSpec(
    kind=Kind.OPTIMIZER,
    name="mppi",
    factory="caster_optim.mppi:MPPIOptimizer",
    config=MPPIConfig,
    summary="Path-integral (softmax-weighted) search with feasible-first weights over a box-bounded vector.",
    capabilities=frozenset({"search"}),
    install_hint=INSTALL_HINT,
)

REPLAY = PluginSpec(
    kind=Kind.OPTIMIZER,
    name="replay",
    factory="caster_optim.replay:ReplayOptimizer",
    config=ReplayConfig,
    summary="Evaluates the initial guess once and returns it unchanged (the Retarget baseline).",
    capabilities=frozenset({"replay"}),
    install_hint=INSTALL_HINT,
)
