"""Training a DP3-style policy: the observations of demonstrations with the targets that followed
them, the network (the skill sampler's encoder and U-Net plus a progress head), the DDPM loss
with the progress head's squared error, AdamW with warm-up and cosine decay, a moving average
of the weights, checkpoints and resume.

One example per recorded camera frame ``f`` of a demonstration (inside a span, for a skill):
the fused cloud at ``f`` (:func:`caster_core.policy.demo_observations`) reduced to its pool by
farthest point sampling, the start row (the commanded TCP and gripper at ``f``, for
``proprioception``; zeros otherwise), the ``H`` rows of frames ``f + 1 ... f + H`` (commanded
TCP in ``W`` as :func:`caster_core.skills.actions_from_poses` rows, the gripper command; past the
span's end its last frame repeated) and the progress label
(:func:`caster_core.policy.motion_progress` over the span).

Reproducible as :mod:`caster_dp3.training` is: every draw from generators seeded by the fit's
seed and the policy's key, checkpoints hold every generator's state.
"""

from __future__ import annotations

import copy
import hashlib
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from caster_core.demos import Demonstration
from caster_core.geometry import matrix_to_pose
from caster_core.policy import CloudSettings, demo_observations, motion_progress
from caster_core.skills import ACTION_SIZE, actions_from_poses
from caster_dp3.config import DP3Config
from caster_dp3.fps import resample_indices
from caster_dp3.network import SkillNet, build_net
from caster_dp3.normalize import MinMax
from caster_dp3.policy_config import DP3PolicyConfig, policy_fingerprint
from caster_dp3.schedule import NoiseSchedule
from caster_dp3.training import _checkpoint_path, _ema_decay, _learning_rate, _save_atomically, skill_seed

__all__ = ["PolicyData", "PolicyNet", "TrainedPolicy", "cloud_settings", "policy_examples", "train_policy"]

CHECKPOINT_FORMAT = "caster-dp3-policy-checkpoint/1"

F = NDArray[np.float64]
Progress = Callable[[Mapping[str, Any]], None]


def cloud_settings(config: DP3PolicyConfig) -> CloudSettings:
    return CloudSettings(tuple(config.workspace_W), config.max_points)


@dataclass(frozen=True)
class Example:
    """One training observation: its cloud ``(N, 3)``, start row ``(10,)``, target rows
    ``(H, 10)`` and progress label."""

    points: F
    start: F
    rows: F
    progress: float


def policy_examples(demo: Demonstration, config: DP3PolicyConfig, seed: int, X_WT: F,
                    spans: Sequence[tuple[int, int]] | None = None) -> list[list[Example]]:
    """Per span ``[start, end)`` of ``demo``'s clock (default: one, the whole clock) the
    examples of the recorded frames inside it (module docstring); ``X_WT`` ``(T, 4, 4)`` the
    commanded TCP. Frames whose cloud is empty are left out."""
    spans = list(spans) if spans is not None else [(0, demo.num_frames)]
    frames = demo_observations(demo, cloud_settings(config), seed, X_WT)
    grip = np.clip(demo.gripper_targets, 0.0, 1.0)
    out = []
    for start, end in spans:
        progress = motion_progress(X_WT, grip, start, end)
        examples = []
        for item in frames:
            if not start <= item.frame < end or item.observation.num_points == 0:
                continue
            rows = np.minimum(np.arange(item.frame + 1, item.frame + 1 + config.horizon), end - 1)
            targets = actions_from_poses(np.stack([matrix_to_pose(x) for x in X_WT[rows]]), grip[rows])
            start_row = (actions_from_poses(matrix_to_pose(X_WT[item.frame]), grip[item.frame]) if config.proprioception
                         else np.zeros(ACTION_SIZE))
            examples.append(Example(np.asarray(item.observation.points_W, np.float64), start_row, targets,
                                    float(progress[item.frame])))
        out.append(examples)
    return out


@dataclass(frozen=True)
class PolicyData:
    """A policy's examples ready for training: each cloud reduced to its pool ``(K, P, 3)``,
    start rows ``(K, 10)``, target rows ``(K, H, 10)``, progress labels ``(K,)``."""

    key: str
    points: F
    starts: F
    rows: F
    progress: F
    fingerprint: str

    @classmethod
    def of(cls, key: str, examples: Sequence[Example], pool: int) -> PolicyData:
        points = np.stack([e.points[resample_indices(e.points, pool)] for e in examples])
        starts = np.stack([e.start for e in examples])
        rows = np.stack([e.rows for e in examples])
        progress = np.array([e.progress for e in examples])
        digest = hashlib.sha256(key.encode())
        for array in (points, starts, rows, progress):
            digest.update(str(array.shape).encode())
            digest.update(np.ascontiguousarray(array).tobytes())
        return cls(key, points, starts, rows, progress, digest.hexdigest()[:16])


def _net_config(config: DP3PolicyConfig) -> DP3Config:
    """The skill sampler's config with this policy's network sizes (what build_net reads)."""
    return DP3Config(num_points=config.num_points, encoder_hidden=tuple(config.encoder_hidden), encoder_dim=config.encoder_dim,
                     step_embed_dim=config.step_embed_dim, channels=tuple(config.channels), kernel_size=config.kernel_size,
                     groups=config.groups, device="cpu")


class PolicyNet(nn.Module):
    """The skill sampler's :class:`~caster_dp3.network.SkillNet` (point encoder, U-Net over the
    ``H`` rows) and a progress head: an MLP from the point feature to a logit."""

    def __init__(self, config: DP3PolicyConfig) -> None:
        super().__init__()
        self.net: SkillNet = build_net(_net_config(config), "actions", 1, config.horizon, ACTION_SIZE)
        self.head = nn.Sequential(nn.Linear(config.encoder_dim, config.progress_hidden), nn.Mish(), nn.Linear(config.progress_hidden, 1))

    def encode(self, points: torch.Tensor, start: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The U-Net's condition ``(B, encoder_dim + 10)`` and the progress ``(B,)`` in [0, 1]."""
        labels = torch.zeros(points.shape[:2], dtype=torch.long, device=points.device)
        feature = self.net.encoder(points, labels)
        return torch.cat([feature, start], dim=-1), torch.sigmoid(self.head(feature)[:, 0])

    def forward(self, x: torch.Tensor, steps: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.net.denoiser(x, steps, cond)


@dataclass(frozen=True)
class TrainedPolicy:
    """What acting needs of one trained policy (the whole demonstration's, or a skill's)."""

    key: str
    examples: int
    point_stats: MinMax
    start_stats: MinMax
    row_stats: MinMax
    weights: dict[str, torch.Tensor]
    fingerprint: str

    def to_state(self) -> dict[str, Any]:
        return {"key": self.key, "examples": self.examples, "point_stats": self.point_stats.to_state(),
                "start_stats": self.start_stats.to_state(), "row_stats": self.row_stats.to_state(),
                "weights": self.weights, "fingerprint": self.fingerprint}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> TrainedPolicy:
        return cls(state["key"], int(state["examples"]), MinMax.from_state(state["point_stats"]),
                   MinMax.from_state(state["start_stats"]), MinMax.from_state(state["row_stats"]), state["weights"],
                   state["fingerprint"])

    def build(self, config: DP3PolicyConfig, device: str) -> PolicyNet:
        net = PolicyNet(config)
        net.load_state_dict(self.weights)
        return net.to(device).eval()


def _batch(data: PolicyData, config: DP3PolicyConfig, rng: np.random.Generator,
           stats: tuple[MinMax, MinMax, MinMax]) -> tuple[NDArray[np.float32], ...]:
    """Normalised points ``(B, N, 3)``, start rows ``(B, 10)``, rows ``(B, H, 10)`` and the
    progress labels ``(B,)``."""
    point_stats, start_stats, row_stats = stats
    chosen = rng.integers(0, len(data.rows), size=config.batch_size)
    pool = data.points.shape[1]
    picks = np.stack([rng.choice(pool, size=config.num_points, replace=pool < config.num_points) for _ in chosen])
    points = data.points[chosen[:, None], picks]
    return (point_stats.normalize(points).astype(np.float32), start_stats.normalize(data.starts[chosen]).astype(np.float32),
            row_stats.normalize(data.rows[chosen]).astype(np.float32), data.progress[chosen].astype(np.float32))


def train_policy(data: PolicyData, config: DP3PolicyConfig, seed: int, folder: Path, device: str,
                 progress: Progress | None = None) -> TrainedPolicy:
    """Train (or resume, or take the finished checkpoint of) one policy on ``data``."""
    own_seed = skill_seed(seed, data.key)
    fingerprint = hashlib.sha256(f"{policy_fingerprint(config)}:{data.fingerprint}:{seed}".encode()).hexdigest()[:16]
    stats = (MinMax.of(data.points.reshape(-1, 3), row_ndim=1), MinMax.of(data.starts, row_ndim=1),
             MinMax.of(data.rows.reshape(-1, ACTION_SIZE), row_ndim=1))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(own_seed % (2**63))
        net = PolicyNet(config)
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
            step, last_loss = int(saved["iteration"]), float(saved["loss"])

    def checkpoint() -> None:
        _save_atomically({"format": CHECKPOINT_FORMAT, "fingerprint": fingerprint, "key": data.key, "iteration": step,
                          "net": net.state_dict(), "ema": ema.state_dict(), "optimizer": optimizer.state_dict(),
                          "numpy_rng": rng.bit_generator.state, "torch_generator": generator.get_state(), "loss": last_loss}, path)

    began = time.perf_counter()
    if progress is not None and step >= config.iterations:
        progress({"policy": data.key, "iteration": step, "iterations": config.iterations, "loss": last_loss, "elapsed_s": 0.0})
    running, counted = 0.0, 0
    while step < config.iterations:
        points, starts, rows, labels = (torch.from_numpy(a).to(device) for a in _batch(data, config, rng, stats))
        for group in optimizer.param_groups:
            group["lr"] = _learning_rate(config, step)
        cond, predicted = net.encode(points, starts)
        loss = schedule.training_loss(lambda x, t, cond=cond: net(x, t, cond), rows, generator)
        loss = loss + config.progress_weight * torch.nn.functional.mse_loss(predicted, labels)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            torch._foreach_lerp_(averaged, current, 1.0 - _ema_decay(config, step))
        step += 1
        running += float(loss.detach())
        counted += 1
        report = step % config.progress_every == 0 or step == config.iterations
        if report:
            last_loss, running, counted = running / counted, 0.0, 0
        if step % config.checkpoint_every == 0 or step == config.iterations:
            checkpoint()
        if report and progress is not None:
            progress({"policy": data.key, "iteration": step, "iterations": config.iterations, "loss": last_loss,
                      "elapsed_s": time.perf_counter() - began})
    weights = {name: value.detach().cpu().clone() for name, value in ema.state_dict().items()}
    return TrainedPolicy(data.key, len(data.rows), *stats, weights, fingerprint)
