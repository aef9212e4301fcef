"""The hand-like occluder, drawn with OpenCV over a rendered frame.

In ``W`` the hand is a palm (an ellipse 9 x 8 cm across, seen face-on), four fingers (1.6 cm
thick, reaching from the palm past the held object's centre, spread 1.8 cm apart across the
forearm) and a thumb on the other side, and a forearm (7 cm thick, 30 cm long, the last 18 cm
in a sleeve colour) going up and away along ``arm_dir``. Each part is projected through the
camera (pinhole, OpenCV axes) and drawn with its projected size (``f * size / depth``), skin
shaded per part, outlined one shade darker, in front of everything (a hand that holds an object
is between it and the camera in these views). Where depth is attached, the drawn pixels get the
palm's depth along the optical axis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from caster_core.types import CameraIntrinsics

F = NDArray[np.float64]

PALM_M = (0.045, 0.04)
FINGER_M = 0.016
FOREARM_M = 0.07
FOREARM_LENGTH_M = 0.30
SLEEVE_FROM_M = 0.12
SLEEVE_RGB = (60, 70, 110)


def _project(points_W: F, X_CW: F, K: CameraIntrinsics) -> tuple[F, F]:
    """Pixel positions ``(N, 2)`` and depths ``(N,)`` of points ``(N, 3)`` in ``W``."""
    p = points_W @ X_CW[:3, :3].T + X_CW[:3, 3]
    z = p[:, 2]
    safe = np.where(z > 1e-3, z, 1e-3)
    return np.stack([K.fx * p[:, 0] / safe + K.cx, K.fy * p[:, 1] / safe + K.cy], axis=1), z


def _pt(uv: F) -> tuple[int, int]:
    return int(round(float(np.clip(uv[0], -1e4, 1e4)))), int(round(float(np.clip(uv[1], -1e4, 1e4))))


def draw_hand(
    frame: NDArray[np.uint8],
    palm_W: F,
    finger_dir_W: F,
    arm_dir_W: F,
    X_CW: F,
    intrinsics: CameraIntrinsics,
    skin: tuple[int, int, int],
    mask: NDArray[np.uint8] | None = None,
) -> float | None:
    """Draw the hand in place on ``frame`` (RGB ``(H, W, 3)``) and, when given, 255 into
    ``mask`` ``(H, W)`` where it is drawn. Returns the palm's depth (m) along the optical axis,
    or ``None`` when the palm is behind the camera (nothing is drawn)."""
    import cv2

    finger = finger_dir_W / (np.linalg.norm(finger_dir_W) + 1e-12)
    across = np.cross(arm_dir_W, finger)
    if np.linalg.norm(across) < 1e-6:
        across = np.cross(arm_dir_W, [0.0, 0.0, 1.0])
    across = across / (np.linalg.norm(across) + 1e-12)
    elbow = palm_W + arm_dir_W * FOREARM_LENGTH_M
    sleeve = palm_W + arm_dir_W * SLEEVE_FROM_M
    wrist = palm_W + arm_dir_W * 0.05
    tips = [palm_W + finger * 0.075 + across * (k - 1.5) * 0.018 for k in range(4)]
    bases = [palm_W + finger * 0.02 + across * (k - 1.5) * 0.018 for k in range(4)]
    thumb = [palm_W - across * 0.035 + finger * 0.01, palm_W - across * 0.045 + finger * 0.06]
    points = np.array([palm_W, elbow, sleeve, wrist, *tips, *bases, *thumb])
    uv, z = _project(points, X_CW, intrinsics)
    if z[0] <= 0.05:
        return None
    scale = intrinsics.fx / z[0]
    skin_arr = np.array(skin, float)
    shades = {name: tuple(int(c) for c in np.clip(skin_arr * f, 0, 255)) for name, f in
              (("arm", 0.92), ("palm", 1.0), ("finger", 0.96), ("edge", 0.7))}
    targets = [frame] if mask is None else [frame, mask]

    def line(a: int, b: int, width_m: float, colour: tuple[int, int, int], depth_index: int = 0) -> None:
        width = max(1, int(round(width_m * intrinsics.fx / max(z[depth_index], 0.05))))
        for image in targets:
            edge = 255 if image is mask else shades["edge"]
            fill = 255 if image is mask else colour
            cv2.line(image, _pt(uv[a]), _pt(uv[b]), edge, width + 2, cv2.LINE_AA)
            cv2.line(image, _pt(uv[a]), _pt(uv[b]), fill, width, cv2.LINE_AA)

    if z[1] > 0.05 and z[2] > 0.05:
        line(2, 1, FOREARM_M * 1.1, SLEEVE_RGB, 2)
        line(3, 2, FOREARM_M, shades["arm"], 3)
    direction = uv[3] - uv[0]
    angle = float(np.degrees(np.arctan2(direction[1], direction[0])))
    axes = (max(1, int(PALM_M[0] * scale)), max(1, int(PALM_M[1] * scale)))
    for image in targets:
        edge = 255 if image is mask else shades["edge"]
        fill = 255 if image is mask else shades["palm"]
        cv2.ellipse(image, _pt(uv[0]), (axes[0] + 1, axes[1] + 1), angle, 0, 360, edge, -1, cv2.LINE_AA)
        cv2.ellipse(image, _pt(uv[0]), axes, angle, 0, 360, fill, -1, cv2.LINE_AA)
    for k in range(4):
        line(8 + k, 4 + k, FINGER_M, shades["finger"])
    line(12, 13, FINGER_M * 1.1, shades["finger"])
    return float(z[0])
