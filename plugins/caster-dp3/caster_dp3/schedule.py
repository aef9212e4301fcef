"""The noise schedule: squared-cosine betas, DDPM training (epsilon prediction by default) and DDIM sampling.

Betas follow the squared-cosine schedule, ``alpha_bar(s) = cos^2(((s / T) + 0.008) / 1.008 *
pi / 2)``, ``beta_t = 1 - alpha_bar(t + 1) / alpha_bar(t)``, clipped to ``[beta_min,
beta_max]``. Training (DDPM) draws a step ``t`` and noise ``eps`` per example, makes
``x_t = sqrt(alpha_bar_t) x_0 + sqrt(1 - alpha_bar_t) eps`` and regresses, by mean squared
error, ``eps`` (``prediction: epsilon``, the default) or ``x_0`` itself (``prediction:
sample``). Sampling is DDIM with eta 0: ``steps`` evenly spaced steps from ``T - 1`` down to
0, each estimating ``x_0`` (clipped when asked; its first row replaced by a known one when
asked) and the noise, then stepping to the next, the last to ``x_0``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

__all__ = ["NoiseSchedule", "squared_cosine_betas"]

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""``(x_t (B, ...), steps (B,)) -> the predicted noise or clean sample (B, ...)``, the
conditioning bound in."""


def squared_cosine_betas(steps: int, beta_min: float, beta_max: float, offset: float = 0.008) -> np.ndarray:
    """``(steps,)`` float64 betas of the squared-cosine schedule, clipped to ``[beta_min, beta_max]``."""
    s = np.arange(steps + 1, dtype=np.float64) / steps
    alpha_bar = np.cos((s + offset) / (1 + offset) * np.pi / 2) ** 2
    return np.clip(1.0 - alpha_bar[1:] / alpha_bar[:-1], beta_min, beta_max)


class NoiseSchedule:
    def __init__(self, steps: int, beta_min: float, beta_max: float, prediction: str = "epsilon") -> None:
        if prediction not in ("epsilon", "sample"):
            raise ValueError(f"prediction must be epsilon or sample, got {prediction!r}")
        self.steps = steps
        self.prediction = prediction
        betas = squared_cosine_betas(steps, beta_min, beta_max)
        self.alpha_bar = np.cumprod(1.0 - betas)  # float64, (steps,)
        self._alpha_bar_t: dict[torch.device, torch.Tensor] = {}

    def _table(self, device: torch.device) -> torch.Tensor:
        if device not in self._alpha_bar_t:
            self._alpha_bar_t[device] = torch.as_tensor(self.alpha_bar, dtype=torch.float32, device=device)
        return self._alpha_bar_t[device]

    def training_loss(self, denoiser: Denoiser, x0: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """The mean squared error of the prediction, one random step and noise per example."""
        batch = x0.shape[0]
        t = torch.randint(0, self.steps, (batch,), generator=generator, device=x0.device)
        eps = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
        ab = self._table(x0.device)[t].view(batch, *([1] * (x0.ndim - 1)))
        x_t = ab.sqrt() * x0 + (1 - ab).sqrt() * eps
        return torch.nn.functional.mse_loss(denoiser(x_t, t), eps if self.prediction == "epsilon" else x0)

    def ddim_steps(self, count: int) -> list[int]:
        """The steps DDIM visits, from ``T - 1`` down to 0, ``min(count, T)`` of them."""
        count = max(1, min(count, self.steps))
        return sorted({int(round(v)) for v in np.linspace(self.steps - 1, 0, count)}, reverse=True)

    @torch.no_grad()
    def ddim_sample(self, denoiser: Denoiser, noise: torch.Tensor, count: int, clip: float | None,
                    known: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """Denoise ``noise`` (``x_T``, ``(B, R, C)``) in ``count`` DDIM steps; returns ``x_0``.
        ``known`` (values ``(R, C)``, bool mask ``(R, C)``), when given, is inpainted: every
        step's clean estimate takes the known entries before the step is taken, so the result
        holds them and the denoiser sees the other entries next to them (the trajectory is
        drawn from where it must begin)."""
        x = noise
        table = self.alpha_bar
        visits = self.ddim_steps(count)
        for i, t in enumerate(visits):
            ab = float(table[t])
            ab_next = float(table[visits[i + 1]]) if i + 1 < len(visits) else 1.0
            steps = torch.full((x.shape[0],), t, device=x.device, dtype=torch.long)
            out = denoiser(x, steps)
            if self.prediction == "epsilon":
                eps = out
                x0 = (x - (1 - ab) ** 0.5 * eps) / ab ** 0.5
            else:
                x0 = out
            if clip is not None:
                x0 = x0.clamp(-clip, clip)
            if known is not None:
                x0 = torch.where(known[1], known[0], x0)
            if clip is not None or self.prediction == "sample" or known is not None:
                eps = (x - ab ** 0.5 * x0) / (1 - ab) ** 0.5
            x = ab_next ** 0.5 * x0 + (1 - ab_next) ** 0.5 * eps
        return x
