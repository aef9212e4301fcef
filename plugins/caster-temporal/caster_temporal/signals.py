"""Reading a demonstration's gripper and torque signals: when each grasp and release settled.

The gripper width is binarized with hysteresis relative to its open width: the gripper counts
as closed once the width falls more than ``close_margin_m`` below the open width, and as open
again once it comes back within ``open_margin_m`` of it. A closed stretch whose width settles
above ``empty_width_m`` held an object (a grasp); one that closes to about nothing missed.

A boundary is placed where the gripper action has settled. The width says when the fingers
stopped moving (it stays within ``settle_tolerance_m`` of its settled value for
``settle_hold_s``); the torque scalar (mean |tau| over the arm's joints, smoothed over
``torque_smoothing_s``) says when the arm stopped feeling the squeeze or the let-go: from the
width's settling on, the first frame whose torque rate is below ``torque_settle_fraction`` of
the action's peak rate (or below ``torque_rate_floor_nm_s``), at most ``max_settle_s`` later; when
the torque does not steady that soon, the arm's own motion dominates it and the width's settling
stands.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from caster_core.demos import Demonstration
from caster_core.errors import BadInputError

__all__ = ["GripperAction", "SignalSettings", "check_signals", "gripper_actions", "moving_average", "open_width", "torque_scalar"]

F = NDArray[np.float64]


class SignalSettings(Protocol):
    """The config fields the signal reading uses (``contact`` and ``vlm`` both have them)."""

    open_width_m: float | None
    close_margin_m: float
    open_margin_m: float
    empty_width_m: float
    min_hold_s: float
    settle_tolerance_m: float
    settle_hold_s: float
    torque_smoothing_s: float
    torque_settle_fraction: float
    torque_rate_floor_nm_s: float
    max_settle_s: float


@dataclass(frozen=True)
class GripperAction:
    """One closed stretch of the gripper, in clock frames.

    ``closing`` the first frame below the closing threshold; ``grasp`` the frame the grasp
    settled; ``leaving`` the last frame the width was still at its held value before opening
    (``None`` when it never opens again); ``release`` the frame the release settled (``None``
    likewise); ``width_m`` the settled width while closed; ``held`` whether it held something.
    """

    closing: int
    grasp: int
    leaving: int | None
    release: int | None
    width_m: float
    held: bool


def check_signals(demo: Demonstration, who: str) -> None:
    """A :class:`BadInputError` naming the first signal with a non-finite value."""
    for name in ("gripper_width", "joint_torques", "ee_poses"):
        values = np.asarray(getattr(demo, name))
        if not np.all(np.isfinite(values)):
            bad = int(np.argwhere(~np.isfinite(values.reshape(values.shape[0], -1)))[0, 0])
            raise BadInputError(f"{who}: the demonstration's {name} is not finite at frame {bad}",
                                "record the demonstration again; a diverged simulation writes NaN")


def moving_average(values: F, window: int) -> F:
    """A centred moving average over ``window`` frames (edges padded with the end values)."""
    values = np.asarray(values, float)
    if window <= 1 or values.size < 2:
        return values.copy()
    window = min(window | 1, 2 * (values.size // 2) + 1)
    half = window // 2
    padded = np.concatenate([np.full(half, values[0]), values, np.full(half, values[-1])])
    return np.convolve(padded, np.ones(window) / window, mode="valid")


def torque_scalar(joint_torques: F, fps: float, smoothing_s: float) -> F:
    """Mean |tau| over the joints ``(T,)`` (N m), smoothed over ``smoothing_s``."""
    return moving_average(np.mean(np.abs(np.asarray(joint_torques, float)), axis=1), int(round(smoothing_s * fps)))


def open_width(width: F, configured: float | None) -> float:
    """The open gripper's width: ``configured``, else the 95th percentile of the width."""
    return float(configured) if configured is not None else float(np.percentile(width, 95))


def _closed_stretches(width: F, open_w: float, close_margin: float, open_margin: float) -> list[tuple[int, int]]:
    """``[a, b)`` per closed stretch: ``a`` the first frame below ``open_w - close_margin``,
    ``b`` the first frame back above ``open_w - open_margin`` (``T`` if never)."""
    stretches, start = [], None
    for t, w in enumerate(width):
        if start is None and w < open_w - close_margin:
            start = t
        elif start is not None and w > open_w - open_margin:
            stretches.append((start, t))
            start = None
    if start is not None:
        stretches.append((start, width.size))
    return stretches


def _settled(width: F, start: int, stop: int, target: float, tolerance: float, hold: int) -> int | None:
    """The first frame in ``[start, stop)`` from which the width stays within ``tolerance`` of
    ``target`` for ``hold`` frames (fewer at the end of the clock)."""
    near = np.abs(width - target) <= tolerance
    for t in range(max(start, 0), min(stop, width.size)):
        if near[t:min(t + hold, width.size)].all():
            return t
    return None


def _torque_settled(rate: F, action_start: int, width_settled: int, limit: int, fraction: float, floor: float) -> int:
    """From ``width_settled``, the first frame whose torque rate is below ``fraction`` of the
    action's peak (or ``floor``), at most ``limit`` frames later; ``width_settled`` itself when
    the torque does not steady that soon (the arm's own motion dominates it)."""
    peak = float(rate[action_start:width_settled + 1].max(initial=0.0))
    threshold = max(fraction * peak, floor)
    for t in range(width_settled, min(width_settled + limit, rate.size - 1) + 1):
        if rate[t] <= threshold:
            return t
    return width_settled


def gripper_actions(demo: Demonstration, settings: SignalSettings) -> list[GripperAction]:
    """The demonstration's closed stretches, in order, with the frames their grasp and release
    settled (module docstring)."""
    fps, width = demo.fps, np.asarray(demo.gripper_width, float)
    T = width.size
    open_w = open_width(width, settings.open_width_m)
    tau = torque_scalar(demo.joint_torques, fps, settings.torque_smoothing_s)
    rate = np.abs(np.gradient(tau)) * fps if T > 1 else np.zeros(T)
    hold = max(1, int(round(settings.settle_hold_s * fps)))
    limit = int(round(settings.max_settle_s * fps))
    tolerance = settings.settle_tolerance_m
    actions = []
    stretches = [(a, b) for a, b in _closed_stretches(width, open_w, settings.close_margin_m, settings.open_margin_m)
                 if (b - a) / fps >= settings.min_hold_s]
    for k, (a, b) in enumerate(stretches):
        next_closing = stretches[k + 1][0] if k + 1 < len(stretches) else T
        held_w = float(np.median(width[a:b]))
        # The closing began where the width last left the open value before a.
        began = a
        while began > 0 and width[began - 1] < open_w - tolerance:
            began -= 1
        grasp_w = _settled(width, a, b, held_w, tolerance, hold)
        grasp_w = a if grasp_w is None else grasp_w
        grasp = _torque_settled(rate, began, grasp_w, limit, settings.torque_settle_fraction, settings.torque_rate_floor_nm_s)
        leaving = release = None
        if b < T:
            near_held = np.flatnonzero(np.abs(width[grasp_w:b] - held_w) <= tolerance)
            leaving = grasp_w + int(near_held[-1]) if near_held.size else b - 1
            release_w = _settled(width, leaving, next_closing, open_w, tolerance, hold)
            release_w = b if release_w is None else release_w
            release = min(_torque_settled(rate, leaving, release_w, limit, settings.torque_settle_fraction,
                                          settings.torque_rate_floor_nm_s), max(next_closing - 1, release_w))
            grasp = min(grasp, leaving)
        actions.append(GripperAction(a, grasp, leaving, release, held_w, held_w > settings.empty_width_m))
    return actions
