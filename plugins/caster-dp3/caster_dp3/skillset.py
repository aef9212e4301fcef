"""What the ``dp3_diffusion`` sampler and effect model share: one trained model per skill key,
fitting them, drawing from them, and the file they are saved in.

A query's points are resampled to ``num_points`` by farthest point sampling (deterministic),
encoded once, and ``num_samples`` chains start from seeded Gaussian noise (drawn on the CPU,
so a seed means the same noise on every device) and are denoised by DDIM, action chains with
their first row pinned to the query's start and the pose of the leading rows every example
reached by the same move from its start given by that move from the query's start
(``inpaint_start``). The rows come back denormalised, float64, their 6D rotations re-orthonormalised (Gram-Schmidt) and, for actions,
the gripper clipped to [0, 1].
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, ConfigError, MissingFileError
from caster_core.model_runtime import require_modules, resolve_device
from caster_core.skills import SkillExample, SkillQuery, rotation_from_6d, rotation_to_6d
from caster_dp3.config import DP3Config, model_fields_dump, model_fingerprint
from caster_dp3.specs import INSTALL

FIELDS_BEFORE = {"effect_origin": "anchor"}
"""Config fields added after files were first saved, with the value a file without them was trained with."""

__all__ = ["DiffusionSkills", "FILE_FORMAT", "NAME"]

NAME = "dp3_diffusion"
FILE_FORMAT = "caster-dp3/1"

F = NDArray[np.float64]


def _group(examples: Sequence[SkillExample], target: str) -> dict[str, list[SkillExample]]:
    """Examples by skill key, each group checked to agree on entities and row shapes."""
    if not examples:
        raise BadInputError(f"{NAME}: fit got no examples", "pass the SkillExamples of at least one skill")
    groups: dict[str, list[SkillExample]] = {}
    for example in examples:
        groups.setdefault(example.skill, []).append(example)
    for key, group in groups.items():
        first = group[0]
        for other in group[1:]:
            if other.entities != first.entities:
                raise BadInputError(f"{NAME}: skill '{key}': example {other.source or '?'} has entities {other.entities}, "
                                    f"the first has {first.entities}", "every example of a skill names the same entities, anchor last")
            if target == "actions" and other.actions.shape != first.actions.shape:
                raise BadInputError(f"{NAME}: skill '{key}': example {other.source or '?'} has {other.horizon} action rows, "
                                    f"the first has {first.horizon}", "resample every example of a skill to the same H")
    return groups


class DiffusionSkills:
    """One diffusion model per skill key; subclasses say what it learns (``target``)."""

    target = "actions"
    kind = "skill_sampler"

    def __init__(self, config: DP3Config) -> None:
        require_modules(NAME, ("torch",), INSTALL)
        from caster_dp3.schedule import NoiseSchedule

        self.config = config
        self.device = resolve_device(NAME, config.device)
        self._fingerprint = model_fingerprint(config)
        self._schedule = NoiseSchedule(config.train_timesteps, config.beta_min, config.beta_max, config.prediction)
        self._trained: dict[str, Any] = {}  # key -> TrainedSkill
        self._nets: dict[str, Any] = {}  # key -> SkillNet, ready to sample

    # --- learning -------------------------------------------------------------------------

    def fit(self, examples: Sequence[SkillExample], seed: int, folder: Path,
            progress: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        """Train one model per skill key (sorted order); checkpoints in ``folder``, resumed when
        they match this config, these examples and this seed. Keeps skills fitted before."""
        from caster_dp3.training import SkillData, torch_runtime, train_skill

        groups = _group(examples, self.target)
        folder = Path(folder)
        pool = max(self.config.num_points, int(round(self.config.pool_factor * self.config.num_points)))
        with torch_runtime(self.config, self.device):
            for key in sorted(groups):
                data = SkillData.of(groups[key], self.target, pool, self.config.held_tolerance_m, self.config.effect_origin)
                trained = train_skill(data, self.config, self._fingerprint, seed, folder, self.device, progress)
                self._trained[key] = trained
                self._nets[key] = trained.build(self.config, self.device)

    def skills(self) -> tuple[str, ...]:
        return tuple(sorted(self._trained))

    # --- drawing ----------------------------------------------------------------------------

    def _draw(self, query: SkillQuery, num_samples: int, seed: int) -> F:
        import torch

        from caster_dp3.fps import resample_indices
        from caster_dp3.training import torch_runtime

        trained = self._trained.get(query.skill)
        if trained is None:
            raise BadInputError(
                f"{NAME}: no {self.target} model for skill '{query.skill}'",
                f"known skills: {', '.join(self.skills()) or 'none (fit or load first)'}",
            )
        if num_samples < 1:
            raise BadInputError(f"{NAME}: num_samples must be at least 1, got {num_samples}", "ask for one sample or more")
        labels = np.asarray(query.point_entity)
        if labels.max() >= len(trained.entities):
            raise BadInputError(f"{NAME}: skill '{query.skill}' has {len(trained.entities)} entities {trained.entities}, "
                                f"but the query labels a point {int(labels.max())}", "point_entity indexes the skill's entities")
        pick = resample_indices(query.points, self.config.num_points)
        net = self._nets[query.skill]
        generator = torch.Generator().manual_seed(int(seed) % 2**64)
        noise = torch.randn((num_samples, trained.rows, trained.columns), generator=generator)
        with torch_runtime(self.config, self.device), torch.inference_mode():
            points = torch.as_tensor(trained.point_stats.normalize(query.points[pick][None]).astype(np.float32), device=self.device)
            start = trained.start_stats.normalize(query.start[None]).astype(np.float32)
            cond = net.condition(points, torch.as_tensor(labels[pick][None], device=self.device), torch.as_tensor(start, device=self.device))
            cond = cond.expand(num_samples, -1)
            known = trained.known_rows(query.start) if self.config.inpaint_start else None
            shown = None
            if known is not None:
                # a start outside the training range (a column every example starts with alike, under per-step
                # statistics, maps far out) is shown to the denoiser at the range's edge; the rows are set exactly below
                values = trained.row_stats.normalize(known[0])  # statistics per column, or per row and column
                if self.config.clip_sample is not None:
                    values = np.clip(values, -self.config.clip_sample, self.config.clip_sample)
                shown = (torch.as_tensor(values, dtype=torch.float32, device=self.device), torch.as_tensor(known[1], device=self.device))
            x0 = self._schedule.ddim_sample(lambda x, t: net(x, t, cond), noise.to(self.device), self.config.ddim_steps,
                                            self.config.clip_sample, shown)
        rows = trained.row_stats.denormalize(x0.double().cpu().numpy())
        if known is not None:
            rows = np.where(known[1], known[0], rows)
        rows[..., 3:9] = rotation_to_6d(rotation_from_6d(rows[..., 3:9]))
        if self.target == "effects" and trained.effect_origin == "centroid":
            from caster_dp3.training import entity_centroids, uncentred_effects

            rows = uncentred_effects(rows, entity_centroids(query.points[pick], labels[pick], len(trained.entities)))
        if self.target == "actions":
            rows[..., 9] = np.clip(rows[..., 9], 0.0, 1.0)
        return np.ascontiguousarray(rows, dtype=np.float64)

    # --- the file ------------------------------------------------------------------------------

    def save(self, path: Path) -> None:
        """Every skill in one file (weights, normalisation, fingerprints, the config)."""
        import torch

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        state = {
            "format": FILE_FORMAT, "kind": self.kind, "config": model_fields_dump(self.config),
            "config_fingerprint": self._fingerprint,
            "skills": {key: trained.to_state() for key, trained in sorted(self._trained.items())},
        }
        partial = path.with_name(path.name + ".partial")
        torch.save(state, partial)
        os.replace(partial, path)

    def load(self, path: Path) -> None:
        """Replace the skills with those of a file :meth:`save` wrote with the same config
        (fields that only change how it runs, such as device, may differ)."""
        import torch

        from caster_dp3.training import TrainedSkill

        path = Path(path)
        if not path.is_file():
            raise MissingFileError(f"{NAME}: no saved {self.kind} at {path}", "save one with save(path) after fit")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - not a torch file, truncated, ...
            raise BadInputError(f"{NAME}: {path} is not a saved dp3_diffusion model ({type(exc).__name__}: {exc})",
                                "point load at a file written by save") from None
        if not isinstance(state, dict) or state.get("format") != FILE_FORMAT:
            raise BadInputError(f"{NAME}: {path} is not a {FILE_FORMAT} file", "point load at a file written by save")
        if state.get("kind") != self.kind:
            raise BadInputError(f"{NAME}: {path} holds a {state.get('kind')}, not a {self.kind}",
                                f"load it into the dp3_diffusion {state.get('kind')}")
        mine = model_fields_dump(self.config)
        theirs = {**FIELDS_BEFORE, **state.get("config", {})}
        differ = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        if differ:
            detail = "; ".join(f"{k}: file {theirs.get(k)!r}, this {mine.get(k)!r}" for k in differ[:6])
            raise ConfigError(f"{NAME}: {path} was saved with a different config ({detail})",
                              "build the model with the config it was saved with")
        trained = {key: TrainedSkill.from_state(value) for key, value in state["skills"].items()}
        self._trained = trained
        self._nets = {key: t.build(self.config, self.device) for key, t in trained.items()}
