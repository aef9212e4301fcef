"""Training one skill's model: batches of freshly augmented examples, DDPM loss, AdamW with a
warm-up and cosine decay, a moving average of the weights, checkpoints and resume.

Reproducible: every random draw comes from generators seeded by the fit's seed and the skill
key (numpy for batches and augmentations, a torch generator for diffusion steps and noise,
torch's random state forked for the initial weights), torch runs with deterministic
algorithms, and a checkpoint holds every generator's state, so a resumed fit ends with the
same weights as one that was never interrupted (on the same machine and device).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from caster_core.skills import SkillExample, rotation_from_6d, rotation_to_6d
from caster_dp3.augment import STILL_TOLERANCE_M, Augmenter, Item, held_entities, shared_from
from caster_dp3.config import DP3Config
from caster_dp3.fps import resample_indices
from caster_dp3.network import SkillNet, build_net
from caster_dp3.normalize import MinMax
from caster_dp3.schedule import NoiseSchedule

__all__ = ["SkillData", "TrainedSkill", "examples_fingerprint", "skill_seed", "torch_runtime", "train_skill"]

CHECKPOINT_FORMAT = "caster-dp3-checkpoint/1"

Progress = Callable[[Mapping[str, Any]], None]


def skill_seed(seed: int, key: str) -> int:
    """The seed of one skill's training: from the fit's seed and the skill key, so a skill
    trains the same whatever other skills are fitted with it."""
    return int.from_bytes(hashlib.sha256(f"{seed}:{key}".encode()).digest()[:8], "little") >> 1


def examples_fingerprint(examples: Sequence[SkillExample]) -> str:
    """A hash of everything training reads from ``examples``, in order."""
    digest = hashlib.sha256()
    for e in examples:
        digest.update("|".join((e.skill, *e.entities)).encode())
        for array in (e.points, e.point_entity, e.start, e.actions, e.effects):
            digest.update(str(array.shape).encode())
            digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()[:16]


@contextlib.contextmanager
def torch_runtime(config: DP3Config, device: str) -> Iterator[None]:
    """Torch's thread count (and on CUDA deterministic algorithms) for the duration, then as
    before. Asking for deterministic algorithms costs torch a 2 s import on first use, which
    the CPU does not need: the CPU kernels these models use give the same result every run."""
    threads = torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    if device.startswith("cuda"):
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    try:
        if config.num_threads is not None:
            torch.set_num_threads(config.num_threads)
        if device.startswith("cuda"):  # the CPU kernels used here are deterministic already
            torch.use_deterministic_algorithms(True, warn_only=True)
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic, warn_only=warn_only)


@dataclass(frozen=True)
class SkillData:
    """One skill's examples, ready for training: each example's cloud reduced to its pool
    (farthest point sampling), the start rows, and the ``rows`` it learns (``target``:
    ``actions`` ``(K, H, 10)`` or ``effects`` ``(K, E, 9)``)."""

    key: str
    entities: tuple[str, ...]
    target: str
    points: NDArray[np.float64]  # (K, P, 3)
    labels: NDArray[np.int64]  # (K, P)
    starts: NDArray[np.float64]  # (K, 10)
    actions: NDArray[np.float64]  # (K, H, 10), for the start statistics and the moving-object warp
    rows: NDArray[np.float64]  # (K, R, C)
    fingerprint: str
    held: bool  # the non-anchor entities move with the TCP in every example
    effect_origin: str = "anchor"  # DP3Config.effect_origin

    @classmethod
    def of(cls, examples: Sequence[SkillExample], target: str, pool: int, held_tolerance_m: float,
           effect_origin: str = "anchor") -> SkillData:
        picks = [resample_indices(e.points, pool) for e in examples]
        return cls(
            key=examples[0].skill, entities=examples[0].entities, target=target,
            points=np.stack([e.points[i].astype(np.float64) for e, i in zip(examples, picks, strict=True)]),
            labels=np.stack([e.point_entity[i] for e, i in zip(examples, picks, strict=True)]),
            starts=np.stack([e.start for e in examples]),
            actions=np.stack([e.actions for e in examples]),
            rows=np.stack([e.actions if target == "actions" else e.effects for e in examples]),
            fingerprint=examples_fingerprint(examples),
            held=held_entities(examples, held_tolerance_m),
            effect_origin=effect_origin,
        )

    def item(self, k: int) -> Item:
        return Item(self.points[k], self.labels[k], self.starts[k], actions=self.actions[k],
                    effects=self.rows[k] if self.target == "effects" else None)

    def rows_of(self, item: Item) -> NDArray[np.float64]:
        """What the network learns of ``item``: its action rows, or its effect rows (centred
        on the entities' centroids for ``effect_origin`` centroid)."""
        rows = item.actions if self.target == "actions" else item.effects
        assert rows is not None
        if self.target == "effects" and self.effect_origin == "centroid":
            return centred_effects(rows, entity_centroids(item.points, item.labels, len(self.entities)))
        return rows


def entity_centroids(points: NDArray[np.float64], labels: NDArray[np.int64], count: int) -> NDArray[np.float64]:
    """``(E, 3)`` the centroid of each entity's points (the origin for an entity without any)."""
    points = np.asarray(points, dtype=np.float64)
    return np.stack([points[labels == e].mean(axis=0) if np.any(labels == e) else np.zeros(3) for e in range(count)])


def centred_effects(effects: NDArray[np.float64], centroids: NDArray[np.float64]) -> NDArray[np.float64]:
    """Effect rows ``(..., E, 9)`` (motions ``[t, R]`` in A) with the translation replaced by
    where the motion takes each entity's centroid ``(E, 3)``: ``R c + t``."""
    out = np.array(effects, dtype=np.float64)
    R = rotation_from_6d(out[..., 3:9])
    out[..., :3] = np.einsum("...ij,...j->...i", R, np.broadcast_to(centroids, out[..., :3].shape)) + out[..., :3]
    return out


def uncentred_effects(rows: NDArray[np.float64], centroids: NDArray[np.float64]) -> NDArray[np.float64]:
    """The inverse of :func:`centred_effects`: ``t = c' - R c``."""
    out = np.array(rows, dtype=np.float64)
    R = rotation_from_6d(out[..., 3:9])
    out[..., :3] = out[..., :3] - np.einsum("...ij,...j->...i", R, np.broadcast_to(centroids, out[..., :3].shape))
    return out


@dataclass(frozen=True)
class TrainedSkill:
    """What sampling needs of one trained skill."""

    key: str
    entities: tuple[str, ...]
    target: str
    rows: int
    columns: int
    point_stats: MinMax
    start_stats: MinMax
    row_stats: MinMax
    moving: bool
    weights: dict[str, torch.Tensor]
    fingerprint: str
    start_moves: tuple[tuple[float, ...], ...] = ()  # per leading row every example moves alike from its start: shift (3,), turn (6D)
    effect_origin: str = "anchor"  # what the effect rows' translation is (DP3Config.effect_origin)

    @property
    def first_row_is_start(self) -> bool:
        """Whether every example's first action row was its start row."""
        return bool(self.start_moves)

    def known_rows(self, start: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]] | None:
        """What a sample of this skill must hold for the ``start`` row ``(10,)``: rows ``(R, C)``
        and the mask ``(R, C)`` of their known entries (row 0 in full; the pose of the next rows
        every example moved alike from its start, that move applied to this start); ``None``
        where the skill's rows do not begin at the start."""
        if not self.start_moves:
            return None
        start = np.asarray(start, dtype=np.float64)
        rows = np.broadcast_to(start, (self.rows, self.columns)).copy()
        mask = np.zeros((self.rows, self.columns), dtype=bool)
        mask[0] = True
        R_start = rotation_from_6d(start[3:9])
        for i, move in enumerate(self.start_moves[1:], start=1):
            rows[i, :3] = start[:3] + np.asarray(move[:3])
            rows[i, 3:9] = rotation_to_6d(R_start @ rotation_from_6d(np.asarray(move[3:9])))
            mask[i, :9] = True
        return rows, mask

    def to_state(self) -> dict[str, Any]:
        return {
            "key": self.key, "entities": list(self.entities), "target": self.target, "rows": self.rows, "columns": self.columns,
            "point_stats": self.point_stats.to_state(), "start_stats": self.start_stats.to_state(), "row_stats": self.row_stats.to_state(), "moving": self.moving,
            "weights": self.weights, "fingerprint": self.fingerprint, "start_moves": [list(move) for move in self.start_moves],
            "effect_origin": self.effect_origin,
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> TrainedSkill:
        return cls(
            key=state["key"], entities=tuple(state["entities"]), target=state["target"], rows=int(state["rows"]),
            columns=int(state["columns"]), point_stats=MinMax.from_state(state["point_stats"]),
            start_stats=MinMax.from_state(state["start_stats"]),
            row_stats=MinMax.from_state(state["row_stats"]), moving=bool(state["moving"]), weights=state["weights"],
            fingerprint=state["fingerprint"],
            # a file from before start_moves: row 0 alone, where its examples began at their start
            start_moves=tuple(tuple(float(v) for v in move) for move in state.get("start_moves", [])) or (
                (NO_MOVE,) if state.get("first_row_is_start") else ()),
            effect_origin=state.get("effect_origin", "anchor"),  # files from before it: the anchor's origin
        )

    def build(self, config: DP3Config, device: str) -> SkillNet:
        net = build_net(config, self.target, len(self.entities), self.rows, self.columns)
        net.load_state_dict(self.weights)
        return net.to(device).eval()


def _statistics(data: SkillData, augmenter: Augmenter, config: DP3Config, rng: np.random.Generator) -> tuple[MinMax, MinMax, MinMax]:
    """Min-max per axis of the points, of the start and action rows together (the start is an
    action row), and of the learned rows (effects per entity and column, actions per column or
    per row and column: ``config.action_normalization``), over the examples and
    ``config.normalization_draws`` augmented copies of each."""
    points, starts, actions = [data.points.reshape(-1, 3)], [data.starts], [data.actions]
    rows = [np.stack([data.rows_of(data.item(k)) for k in range(len(data.rows))])]
    if augmenter.active:
        for _ in range(config.normalization_draws):
            for k in range(len(data.rows)):
                item, _ = augmenter(data.item(k), rng)
                points.append(item.points)
                starts.append(item.start[None])
                actions.append(item.actions[None])  # type: ignore[index]
                rows.append(data.rows_of(item)[None])
    start_stats = MinMax.of(np.concatenate([np.concatenate(starts)[:, None], np.concatenate(actions)], axis=1), row_ndim=1)
    per_row = data.target == "effects" or config.action_normalization == "step"
    row_stats = MinMax.of(np.concatenate(rows), row_ndim=2 if per_row else 1)
    return MinMax.of(np.concatenate(points), row_ndim=1), start_stats, row_stats


def _batch(data: SkillData, augmenter: Augmenter, config: DP3Config, rng: np.random.Generator,
           stats: tuple[MinMax, MinMax, MinMax]) -> tuple[NDArray[Any], ...]:
    """Normalised ``points (B, N, 3)``, ``labels (B, N)``, normalised ``starts (B, 10)`` and ``rows``."""
    point_stats, start_stats, row_stats = stats
    chosen = rng.integers(0, len(data.rows), size=config.batch_size)
    count = config.num_points
    points, labels, starts, rows = [], [], [], []
    for k in chosen:
        item = data.item(int(k))
        keep = np.ones(len(item.points), dtype=bool)
        if augmenter.active:
            item, keep = augmenter(item, rng)
        visible = np.flatnonzero(keep)
        if len(visible) == count:
            pick = visible
        else:
            pick = rng.choice(visible, size=count, replace=len(visible) < count)
        points.append(item.points[pick])
        labels.append(item.labels[pick])
        starts.append(item.start)
        rows.append(data.rows_of(item))
    return (point_stats.normalize(np.stack(points)).astype(np.float32), np.stack(labels), start_stats.normalize(np.stack(starts)).astype(np.float32),
            row_stats.normalize(np.stack(rows)).astype(np.float32))


def _learning_rate(config: DP3Config, step: int) -> float:
    if step < config.warmup_iterations:
        return config.lr * (step + 1) / config.warmup_iterations
    span = max(config.iterations - config.warmup_iterations, 1)
    return config.lr * 0.5 * (1.0 + math.cos(math.pi * (step - config.warmup_iterations) / span))


def _ema_decay(config: DP3Config, step: int) -> float:
    return min(config.ema_max_decay, 1.0 - (1.0 + step) ** -config.ema_power)


def _checkpoint_path(folder: Path, key: str) -> Path:
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in key).strip("_")[:48]
    return folder / f"{safe}-{hashlib.sha256(key.encode()).hexdigest()[:8]}" / "checkpoint.pt"


def _save_atomically(state: dict[str, Any], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    torch.save(state, partial)
    os.replace(partial, path)


def train_skill(data: SkillData, config: DP3Config, model_fingerprint: str, seed: int, folder: Path,
                device: str, progress: Progress | None = None) -> TrainedSkill:
    """Train (or resume, or take the finished checkpoint of) one skill's model."""
    own_seed = skill_seed(seed, data.key)
    fingerprint = hashlib.sha256(f"{model_fingerprint}:{data.fingerprint}:{data.target}:{seed}".encode()).hexdigest()[:16]
    moving = _moves_held(data, config)
    settle = shared_from(data.actions, config.moving_settle_tolerance_m) if config.moving_settle == "shared_rows" else None
    augmenter = Augmenter(config, len(data.entities), moving, settle)
    stats = _statistics(data, augmenter, config, np.random.default_rng([own_seed, 1]))
    rows, columns = data.rows.shape[1:]
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(own_seed % (2**63))
        net = build_net(config, data.target, len(data.entities), rows, columns)
    net.to(device).train()
    ema = copy.deepcopy(net).eval().requires_grad_(False)
    optimizer = torch.optim.AdamW(net.parameters(), lr=config.lr, betas=tuple(config.adam_betas), weight_decay=config.weight_decay,
                                  foreach=True)
    averaged, current = list(ema.parameters()), list(net.parameters())
    rng = np.random.default_rng([own_seed, 2])
    generator = torch.Generator(device=device)
    generator.manual_seed(own_seed % (2**63))
    schedule = NoiseSchedule(config.train_timesteps, config.beta_min, config.beta_max, config.prediction)
    step, last_loss = 0, float("nan")
    path = _checkpoint_path(folder, data.key)
    if path.is_file():
        saved = torch.load(path, map_location=device, weights_only=True)
        if saved.get("format") == CHECKPOINT_FORMAT and saved.get("fingerprint") == fingerprint:
            net.load_state_dict(saved["net"])
            ema.load_state_dict(saved["ema"])
            optimizer.load_state_dict(saved["optimizer"])
            rng.bit_generator.state = saved["numpy_rng"]
            generator.set_state(saved["torch_generator"].cpu())
            step = int(saved["iteration"])
            last_loss = float(saved["loss"])

    def checkpoint() -> None:
        _save_atomically({
            "format": CHECKPOINT_FORMAT, "fingerprint": fingerprint, "key": data.key, "iteration": step,
            "net": net.state_dict(), "ema": ema.state_dict(), "optimizer": optimizer.state_dict(),
            "numpy_rng": rng.bit_generator.state, "torch_generator": generator.get_state(), "loss": last_loss,
        }, path)

    began = time.perf_counter()
    if progress is not None and step >= config.iterations:  # a finished checkpoint: nothing to train
        progress({"skill": data.key, "iteration": step, "iterations": config.iterations, "loss": last_loss, "elapsed_s": 0.0})
    running, counted = 0.0, 0
    while step < config.iterations:
        points, labels, starts, targets = (torch.from_numpy(a).to(device) for a in _batch(data, augmenter, config, rng, stats))
        for group in optimizer.param_groups:
            group["lr"] = _learning_rate(config, step)
        cond = net.condition(points, labels, starts)
        loss = schedule.training_loss(lambda x, t, cond=cond: net(x, t, cond), targets, generator)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        with torch.no_grad():  # average <- decay * average + (1 - decay) * current
            torch._foreach_lerp_(averaged, current, 1.0 - _ema_decay(config, step))
        step += 1
        running += float(loss.detach())
        counted += 1
        report = step % config.progress_every == 0 or step == config.iterations
        if report:
            last_loss, running, counted = running / counted, 0.0, 0
        if step % config.checkpoint_every == 0 or step == config.iterations:
            checkpoint()  # before the callback: a callback that stops the fit loses nothing
        if report and progress is not None:
            progress({"skill": data.key, "iteration": step, "iterations": config.iterations, "loss": last_loss,
                      "elapsed_s": time.perf_counter() - began})
    weights = {name: value.detach().cpu().clone() for name, value in ema.state_dict().items()}
    return TrainedSkill(data.key, data.entities, data.target, rows, columns, *stats, moving, weights, fingerprint,
                        start_moves(data) if data.target == "actions" else (), data.effect_origin)


NO_MOVE = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
"""A row's move from the start when it is the start: no shift, the identity turn (6D)."""


def start_moves(data: SkillData) -> tuple[tuple[float, ...], ...]:
    """The leading action rows every example reaches by the same move from its start row
    (shift within ``STILL_TOLERANCE_M``, turn within 1e-3 per 6D entry, both in ``A``): the arm
    waiting while the gripper closes, then lifting straight up. Per such row the shift (3,)
    and the turn ``R_start^T R`` (6D); nothing unless every example's first row is its start
    row, row 0 alone for a single example (one example agrees with itself everywhere)."""
    if not np.allclose(data.actions[:, 0], data.starts, atol=1e-6):
        return ()
    if len(data.starts) < 2:
        return (NO_MOVE,)
    R_start = rotation_from_6d(data.starts[:, None, 3:9])
    shifts = data.actions[..., :3] - data.starts[:, None, :3]
    turns = rotation_to_6d(np.swapaxes(R_start, -1, -2) @ rotation_from_6d(data.actions[..., 3:9]))  # (K, H, 6)
    alike = (np.ptp(shifts, axis=0).max(axis=-1) <= STILL_TOLERANCE_M) & (np.ptp(turns, axis=0).max(axis=-1) <= 1e-3)
    count = int(np.argmin(alike)) if not alike.all() else len(alike)
    moves = np.concatenate([shifts[0, :count], turns[0, :count]], axis=-1)
    return tuple(tuple(float(v) for v in row) for row in moves)


def _moves_held(data: SkillData, config: DP3Config) -> bool:
    """Whether the moving-object augmentation applies to this skill."""
    if config.moving_object == "never" or len(data.entities) < 2:
        return False
    if config.moving_object == "always":
        return True
    return data.held
