"""The ``rigid_flow`` Tracker: sparse Lucas-Kanade flow lifted to 3-D, with a robust rigid fit.

Per object (frames: ``W`` world, ``C`` the static camera with OpenCV axes, pixels ``(u, v)``
= (column, row)):

1. First-frame mask from ``observation.segmentation`` + ``labels``; the object's first-frame
   pose ``X_WO(0)`` is its pose in the scene's initial state (``initial_poses``: hinged parts
   at their initial angle), which the observation shows.
2. Depth per frame: ``video.depth`` aligned to the observation's metric depth by one
   scale-and-shift ``a * d + b`` fitted over the static background of frame 0 (pixels outside
   every object mask) with Huber-weighted iteratively reweighted least squares; the same
   pixels give the estimator's relative noise.
3. Corner features (``cv2.goodFeaturesToTrack``) inside the eroded mask of frame 0, lifted to
   reference points ``P0`` in ``W`` with the observation's metric depth where it agrees with
   the aligned video depth (else the video depth), ``intrinsics`` and ``X_WC``.
4. Each frame: pyramidal LK forward and backward; points failing the forward-backward check
   are dropped. Points are lifted with that frame's depth to ``Q``; a 3-point Kabsch RANSAC
   gives ``X_t`` with ``Q ~ X_t P0``, refined by Gauss-Newton on the inliers' pixels and
   depths (noise-weighted) with a rotation prior around the constant-angular-velocity
   prediction (rotation held with fewer than ``min_rotation_points`` inliers); outliers are
   dropped. Without video depth the fit is PnP RANSAC on ``(P0, pixels)`` and confidence is
   scaled down.
5. When fewer than ``reseed_ratio`` of the points remain, new corners are seeded inside the
   propagated mask (the frame-0 object cloud moved by the current ``X_t`` and projected),
   keeping only those whose depth agrees with the propagated depth (an occluding hand is
   nearer the camera and is rejected).
6. A frame without a fit searches the whole frame for the object (ORB matches of its frame-0
   keypoints, 3-D RANSAC, the same refinement); lost runs between two tracked frames are
   interpolated.
7. With video depth, the pose is checked against the scene's geometry of the object
   (:mod:`caster_vision.tracking.model_fit`: its surface samples rendered into the frame and
   compared with the aligned depth and a frame-0 colour model). A hinged part (a lid) is
   searched every frame over its one hinge angle, with its parent where the scene puts it:
   flow loses a lid seen edge-on, the search does not. With ``model_search: all``, free
   objects are searched too where flow is weak, and a flow pose the camera sees through is
   marked lost. The tracked points are re-anchored to an accepted pose.
8. ``X_WO(t) = X_t X_WO(0)``; a lost frame has confidence 0. Confidence = inlier fraction x
   (1 - rms residual / threshold). :func:`appearance_check` then loses the frames where the
   frame does not show the object where the track puts it (gone, or another colour), scales
   confidence by how well it does, and lowers it for poses below the table. Poses are
   smoothed by a forward-backward exponential filter (SLERP on rotation).

Objects with too few corners (tiny or featureless) fall back to a template match of the
mask's bounding box (translation only, rotation held at the first-frame pose).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from caster_core.camera import align_depth, back_project, project
from caster_core.errors import BadInputError
from caster_core.geometry import (
    matrix_to_pose,
    normalize_quat,
    pose_to_matrix,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    rotvec_from_quat,
)
from caster_core.scene import ObjectSpec, hinge_transform, initial_poses
from caster_core.shapes import object_parts
from caster_core.specs import TaskSpec
from caster_core.types import CameraIntrinsics, ObjectTrack, Observation, Video
from caster_vision.specs import RigidFlowConfig
from caster_vision.tracking.model_fit import ColourModel, SurfaceModel, pose_scores, search_angle, search_pose, surface_model

__all__ = [
    "RigidFlowTracker",
    "align_depth",
    "back_project",
    "fill_gaps",
    "first_frame_masks",
    "kabsch",
    "project",
    "reference_depth",
    "refine_rgbd",
    "depth_noise",
    "ransac_rigid",
    "smooth_poses",
]

F = NDArray[np.float64]


# --- camera geometry ------------------------------------------------------------------------


def _sample(image: NDArray[np.float32], uv: NDArray[np.floating]) -> F:
    """Nearest-pixel values of ``image`` ``(H, W)`` at ``uv`` ``(N, 2)``; 0 outside."""
    H, W = image.shape
    j = np.rint(uv[:, 0]).astype(int)
    i = np.rint(uv[:, 1]).astype(int)
    inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    out = np.zeros(len(uv))
    out[inside] = image[i[inside], j[inside]]
    return out


def _sample_patch(image: NDArray[np.float32], uv: NDArray[np.floating], radius: int) -> F:
    """Median of the known (> 0) values of ``image`` ``(H, W)`` in the ``(2 radius + 1)``-px
    square around each of ``uv`` ``(N, 2)`` (suppresses per-pixel depth noise); 0 where none."""
    if radius <= 0 or len(uv) == 0:
        return _sample(image, uv)
    H, W = image.shape
    offsets = np.arange(-radius, radius + 1)
    j = np.clip(np.rint(uv[:, 0]).astype(int)[:, None, None] + offsets[None, None, :], 0, W - 1)
    i = np.clip(np.rint(uv[:, 1]).astype(int)[:, None, None] + offsets[None, :, None], 0, H - 1)
    values = image[i, j].reshape(len(uv), -1).astype(float)
    values[values <= 0] = np.nan
    out = np.zeros(len(uv))
    known = np.isfinite(values).any(axis=1)
    out[known] = np.nanmedian(values[known], axis=1)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
    return np.where(inside, out, 0.0)


# --- rigid fits -----------------------------------------------------------------------------


def kabsch(P: F, Q: F) -> tuple[F, F]:
    """Least-squares rotations ``(..., 3, 3)`` and translations ``(..., 3)`` with
    ``Q ~ R P + t`` for point sets ``(..., n, 3)`` (batched)."""
    cp, cq = P.mean(axis=-2), Q.mean(axis=-2)
    H = np.swapaxes(P - cp[..., None, :], -1, -2) @ (Q - cq[..., None, :])
    U, _, Vt = np.linalg.svd(H)
    V, Ut = np.swapaxes(Vt, -1, -2), np.swapaxes(U, -1, -2)
    d = np.sign(np.linalg.det(V @ Ut))
    D = np.zeros(H.shape)
    D[..., 0, 0] = 1.0
    D[..., 1, 1] = 1.0
    D[..., 2, 2] = np.where(d == 0, 1.0, d)
    R = V @ D @ Ut
    t = cq - (R @ cp[..., None])[..., 0]
    return R, t


def ransac_rigid(P: F, Q: F, iterations: int, threshold_m: float, rng: np.random.Generator) -> tuple[F, NDArray[np.bool_], float] | None:
    """Robust ``X`` (4x4) with ``Q ~ X P`` for correspondences ``(n, 3)``: 3-point Kabsch
    hypotheses, the one with most inliers (residual < ``threshold_m``) refitted on its inliers
    twice. Returns ``(X, inlier mask (n,), rms inlier residual m)``, or None for n < 3."""
    n = len(P)
    if n < 3:
        return None
    idx = rng.integers(0, n, size=(iterations, 3))
    R, t = kabsch(P[idx], Q[idx])
    residual = np.linalg.norm(np.einsum("bij,nj->bni", R, P) + t[:, None, :] - Q[None], axis=-1)
    best = int(np.argmax((residual < threshold_m).sum(axis=1)))
    inliers = residual[best] < threshold_m
    if inliers.sum() < 3:
        return None
    for _ in range(2):
        R1, t1 = kabsch(P[inliers], Q[inliers])
        res = np.linalg.norm(P @ R1.T + t1 - Q, axis=1)
        new = res < threshold_m
        if new.sum() < 3:
            break
        inliers = new
    R1, t1 = kabsch(P[inliers], Q[inliers])
    res = np.linalg.norm(P @ R1.T + t1 - Q, axis=1)
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R1, t1
    return X, inliers, float(np.sqrt(np.mean(res[inliers] ** 2)))


def _skew(a: F) -> F:
    """``(N, 3, 3)`` cross-product matrices of vectors ``(N, 3)``."""
    out = np.zeros((len(a), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    return out


def refine_rgbd(X: F, P: F, uv: F, z: F, sigma_z: F, intrinsics: CameraIntrinsics, X_WC: F, sigma_px: float,
                R_prior: F | None = None, sigma_rad: float = np.inf, iterations: int = 5, huber: float = 2.0) -> F:
    """Refine ``X`` (4x4, ``Q ~ X P``) by Gauss-Newton on the reprojection error of the moved
    points ``X P`` ``(n, 3)`` (W) against pixels ``uv`` ``(n, 2)`` (std ``sigma_px``) and on
    their camera depth against measured depths ``z`` ``(n,)`` (std ``sigma_z`` ``(n,)`` m),
    Huber-weighted (``huber`` std), plus a prior that keeps the rotation near ``R_prior``
    (3x3, std ``sigma_rad`` per axis). Sharp pixels constrain the rotation that depth noise
    alone leaves loose; the prior keeps a few points from turning the object at random."""
    K = intrinsics
    R_CW = X_WC[:3, :3].T
    t_CW = -R_CW @ X_WC[:3, 3]
    X = X.copy()
    prior = R_prior is not None and np.isfinite(sigma_rad)
    for _ in range(iterations):
        p = P @ X[:3, :3].T + X[:3, 3]
        c = p.mean(axis=0)
        pc = p @ R_CW.T + t_CW
        depth = np.maximum(pc[:, 2], 1e-6)
        e = np.stack([(K.fx * pc[:, 0] / depth + K.cx - uv[:, 0]) / sigma_px,
                      (K.fy * pc[:, 1] / depth + K.cy - uv[:, 1]) / sigma_px,
                      (pc[:, 2] - z) / sigma_z], axis=1)
        w = np.minimum(1.0, huber / np.maximum(np.abs(e), 1e-12))
        D = np.zeros((len(p), 3, 3))  # d(u, v, z) / d p_C, each row over its std
        D[:, 0, 0] = K.fx / depth / sigma_px
        D[:, 0, 2] = -K.fx * pc[:, 0] / depth**2 / sigma_px
        D[:, 1, 1] = K.fy / depth / sigma_px
        D[:, 1, 2] = -K.fy * pc[:, 1] / depth**2 / sigma_px
        D[:, 2, 2] = 1.0 / sigma_z
        G = np.concatenate([-_skew(p - c), np.broadcast_to(np.eye(3), (len(p), 3, 3))], axis=2)  # d p / d (w, tau)
        J = D @ R_CW @ G  # (n, 3, 6)
        Jw = J * w[:, :, None]
        H = np.einsum("nki,nkj->ij", Jw, J)
        g = np.einsum("nki,nk->i", Jw, e)
        if prior:
            r_prior = cv2.Rodrigues(X[:3, :3] @ R_prior.T)[0].ravel()
            H[:3, :3] += np.eye(3) / sigma_rad**2
            g[:3] += r_prior / sigma_rad**2
        H += np.eye(6) * 1e-9 * (np.trace(H) + 1.0)
        step = -np.linalg.solve(H, g)
        dR = cv2.Rodrigues(step[:3].reshape(3, 1))[0]
        X[:3, :3] = dR @ X[:3, :3]
        X[:3, 3] = dR @ (X[:3, 3] - c) + c + step[3:]
        if np.linalg.norm(step[:3]) < 1e-6 and np.linalg.norm(step[3:]) < 1e-6:
            break
    return X


# --- inputs ---------------------------------------------------------------------------------


def first_frame_masks(observation: Observation, names: Sequence[str]) -> dict[str, NDArray[np.bool_]]:
    """``bool (H, W)`` mask per object name from the observation's segmentation + labels;
    raises BadInputError when the segmentation is missing or a mask is empty."""
    if observation.segmentation is None or not observation.labels:
        raise BadInputError(
            "rigid_flow: the observation has no segmentation/labels to take first-frame masks from",
            "render the observation with segmentation (the twin's render) or build it from mask files (docs/trackers/rigid_flow.md)",
        )
    ids = {name: i for i, name in observation.labels.items()}
    masks: dict[str, NDArray[np.bool_]] = {}
    for name in names:
        mask = observation.segmentation == ids[name] if name in ids else np.zeros(observation.segmentation.shape, bool)
        if not mask.any():
            raise BadInputError(
                f"rigid_flow: the first-frame mask of '{name}' is empty (labels: {sorted(ids)})",
                "the object must be visible in the observation; check the segmentation ids and labels",
            )
        masks[name] = mask
    return masks


def _check_calibration(video: Video, observation: Observation) -> None:
    k = observation.intrinsics
    if video.size != (k.width, k.height):
        raise BadInputError(
            f"rigid_flow: the video is {video.size[0]}x{video.size[1]} but the calibration is {k.width}x{k.height}",
            "the intrinsics must be those of the camera that recorded the video",
        )
    X = observation.X_WC
    R = X[:3, :3]
    rigid = bool(np.all(np.isfinite(X))) and np.allclose(R.T @ R, np.eye(3), atol=1e-4) and np.linalg.det(R) > 0
    if not rigid or not np.allclose(X[3], [0, 0, 0, 1]):
        raise BadInputError(
            "rigid_flow: the camera calibration is missing or invalid (X_WC is not a rigid transform)",
            "give X_WC, the camera pose in the world with OpenCV axes, as a 4x4 rigid transform",
        )
    if not np.any(observation.depth > 0):
        raise BadInputError(
            "rigid_flow: the observation has no depth (all zeros)",
            "the observation needs metric depth (m) to lift the first frame to 3-D",
        )


def depth_noise(depth: NDArray[np.float32], reference: NDArray[np.float32], background: NDArray[np.bool_]) -> float:
    """Relative per-pixel noise (std / depth) of the aligned video depth ``depth`` ``(H, W)``
    against the metric ``reference`` over ``background`` pixels (1.4826 x the median absolute
    relative residual); 0.02 when too few pixels overlap."""
    valid = background & (depth > 0) & (reference > 0)
    if valid.sum() < 10:
        return 0.02
    r = np.abs(depth[valid] - reference[valid]) / reference[valid]
    return float(max(1.4826 * np.median(r), 1e-4))


def reference_depth(observed: NDArray[np.float32], video0: NDArray[np.float32] | None,
                    tolerance_m: float) -> NDArray[np.float32]:
    """Frame-0 depth ``(H, W)`` (m) that lifts the reference points: the observation's metric
    depth where it agrees with the aligned video depth of frame 0 ``video0`` within
    ``tolerance_m`` (the same view, so the exact depth replaces the noisy estimate), the video
    depth where they disagree (the video's first frame differs there), and the observation's
    depth alone without video depth. The comparison uses the 5x5 median of the video depth
    (per-pixel estimator noise would reject good pixels)."""
    observed = np.asarray(observed, np.float32)
    if video0 is None:
        return observed
    video0 = np.asarray(video0, np.float32)
    agree = (observed > 0) & (np.abs(observed - cv2.medianBlur(video0, 5)) <= tolerance_m)
    return np.where(agree, observed, video0).astype(np.float32)


def _parabola(values: NDArray[np.floating]) -> float:
    """Sub-pixel offset in [-0.5, 0.5] of the minimum of three samples around the middle one
    (0 when not three or not a strict minimum)."""
    if len(values) != 3:
        return 0.0
    a, b, c = (float(x) for x in values)
    curvature = a - 2.0 * b + c
    return float(np.clip(0.5 * (a - c) / curvature, -0.5, 0.5)) if curvature > 1e-12 else 0.0


def _box_mean(image: NDArray[np.float32], top: int, left: int, height: int, width: int) -> float:
    """Mean of ``image`` ``(H, W)`` over the box at ``(top, left)`` of ``height`` x ``width`` px."""
    return float(image[top:top + height, left:left + width].mean())


CHANGE = 60  # summed |RGB| difference from frame 0 (0-765) of a pixel where something arrived


def arrived(frame: NDArray[np.uint8], frame0: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Pixels ``(H, W)`` of ``frame`` that differ from frame 0 (summed RGB difference over
    ``CHANGE``): where an object can have gone. A table the colour of the bread was that
    colour in frame 0 already."""
    return np.abs(frame.astype(np.int16) - frame0.astype(np.int16)).sum(axis=-1) > CHANGE


def find_by_colour(probability: NDArray[np.float32], height: int, width: int, share: float) -> tuple[int, int, float] | None:
    """The ``height`` x ``width`` window of an object-probability image ``(H, W)`` with the
    most object colour: ``(top, left, ratio)`` with ``ratio`` its mean over ``share`` (frame
    0's own box), or None when the best holds less than half of ``share``. Callers that
    search the whole frame zero the pixels that have not changed since frame 0
    (:func:`arrived`)."""
    H, W = probability.shape
    density = cv2.boxFilter(probability, -1, (width, height), anchor=(0, 0), borderType=cv2.BORDER_CONSTANT)
    density = density[: H - height + 1, : W - width + 1]
    top, left = np.unravel_index(int(np.argmax(density)), density.shape)
    ratio = float(density[top, left]) / max(share, 1e-9)
    return (int(top), int(left), min(1.0, ratio)) if ratio >= 0.5 else None


def fill_gaps(motions: Sequence[F], visible: NDArray[np.bool_]) -> list[F]:
    """Motions ``(4, 4)`` per frame with every run of lost frames that has a tracked frame on
    both sides interpolated between them (linear in position, geodesic in rotation) instead of
    held: an object that was hidden and is found elsewhere moved meanwhile. Runs at the end
    stay held."""
    out = [np.array(X, float) for X in motions]
    T = len(out)
    t = 1
    while t < T:
        if visible[t]:
            t += 1
            continue
        end = t
        while end < T and not visible[end]:
            end += 1
        if end < T:
            a, b = matrix_to_pose(out[t - 1]), matrix_to_pose(out[end])
            delta = rotvec_from_quat(quat_multiply(quat_conjugate(a[3:]), b[3:]))
            for k in range(t, end):
                s = (k - t + 1) / (end - t + 1)
                q = normalize_quat(quat_multiply(a[3:], quat_from_rotvec(s * delta)))
                out[k] = pose_to_matrix(np.concatenate([a[:3] + s * (b[:3] - a[:3]), q]))
        t = end
    return out


# --- is it still the object? -----------------------------------------------------------------


def appearance_check(video: Video, depth: NDArray[np.float32] | None, obs: Observation, mask0: NDArray[np.bool_],
                     colour: ColourModel, motions: Sequence[F], visible: NDArray[np.bool_], confidence: F,
                     table_height_m: float, cfg: RigidFlowConfig) -> tuple[NDArray[np.bool_], F]:
    """Visibility and confidence ``(T,)`` after checking each tracked frame against what the
    frame shows where the track puts the object.

    The frame-0 points of the object (its mask with observation depth, up to
    ``appearance_points``) are moved by the frame's motion and projected. Where the frame's
    depth is nearer than a point by more than ``appearance_tolerance_m`` something is in front
    (the hand): the point is not judged. Farther: the object is not there (mismatch). At the
    point's depth, or without video depth: it matches when the pixel has the object's colour
    (frame-0 colour model, probability >= 0.5). The share of matches, against the same share in
    frame 0, is the frame's appearance; under ``lost_appearance`` the frame is lost (not
    visible, confidence 0), else confidence is scaled by it (capped at 1). A frame with fewer
    than ``appearance_min_points`` judged points keeps its verdict. A pose whose lowest point
    lies below the table scales confidence by ``1 - below / below_table_scale_m``."""
    ii, jj = np.nonzero(mask0 & (obs.depth > 0))
    if len(ii) < cfg.appearance_min_points:
        return visible, confidence
    step = max(1, len(ii) // cfg.appearance_points)
    ii, jj = ii[::step], jj[::step]
    points_W = back_project(np.stack([jj, ii], 1).astype(float), obs.depth[ii, jj], obs.intrinsics, obs.X_WC)
    H, W = mask0.shape
    visible, confidence = visible.copy(), confidence.copy()

    def share(t: int, moved_W: F) -> float | None:
        uv, z = project(moved_W, obs.intrinsics, obs.X_WC)
        ok = np.isfinite(uv).all(axis=1)
        u, v = np.round(uv[ok, 0]).astype(int), np.round(uv[ok, 1]).astype(int)
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        u, v, z = u[inside], v[inside], z[ok][inside]
        if len(u) < cfg.appearance_min_points:
            return None
        looks = colour.probability(video.frames[t][v, u][None])[0] >= 0.5
        if depth is None:
            return float(looks.mean())
        d = depth[t][v, u]
        known = d > 0
        hidden = known & (d < z - cfg.appearance_tolerance_m)
        absent = known & (d > z + cfg.appearance_tolerance_m)
        judged = ~hidden
        if judged.sum() < cfg.appearance_min_points:
            return None
        return float((looks & ~absent)[judged].mean())

    reference = share(0, points_W @ motions[0][:3, :3].T + motions[0][:3, 3])
    if not reference:
        return visible, confidence
    for t in range(1, len(motions)):
        moved_W = points_W @ motions[t][:3, :3].T + motions[t][:3, 3]
        if visible[t]:
            seen = share(t, moved_W)
            if seen is not None:
                ratio = seen / reference
                if ratio < cfg.lost_appearance:
                    visible[t], confidence[t] = False, 0.0
                    continue
                confidence[t] *= min(1.0, ratio)
        lowest = float(moved_W[:, 2].min()) - table_height_m
        if lowest < -cfg.appearance_tolerance_m:
            confidence[t] *= max(0.0, 1.0 + lowest / cfg.below_table_scale_m)
    return visible, confidence


# --- smoothing ------------------------------------------------------------------------------


def smooth_poses(poses: F, alpha: float, rotation_alpha: float | None = None) -> F:
    """Forward-backward exponential smoothing of poses ``(T, 7)``: positions linearly by
    ``alpha``, rotations by SLERP toward each sample by ``rotation_alpha`` (default ``alpha``);
    1 = unchanged."""
    beta = alpha if rotation_alpha is None else rotation_alpha
    if (alpha >= 1.0 and beta >= 1.0) or len(poses) < 2:
        return poses.copy()

    def one_pass(x: F) -> F:
        out = x.copy()
        for t in range(1, len(x)):
            out[t, :3] = out[t - 1, :3] + alpha * (x[t, :3] - out[t - 1, :3])
            step = rotvec_from_quat(quat_multiply(quat_conjugate(out[t - 1, 3:]), x[t, 3:]))
            out[t, 3:] = normalize_quat(quat_multiply(out[t - 1, 3:], quat_from_rotvec(beta * step)))
        return out

    return one_pass(one_pass(poses)[::-1])[::-1].copy()


# --- re-detection by colour ---------------------------------------------------------------------


class ColourSearch:
    """Finds a lost object again by its frame-0 colour where the frame has changed since
    frame 0: the window the size of its frame-0 mask's bounding box with the most object
    colour (:func:`find_by_colour`), lifted with the frame's depth at its object-coloured
    pixels. An object that stays where it was needs no finding (its held pose is right). Small or plain objects (an orange carried in
    the hand) have too few ORB keypoints for :meth:`RigidFlowTracker._relocalize`."""

    def __init__(self, frame0: NDArray[np.uint8], mask0: NDArray[np.bool_], colour: ColourModel, centre0_W: F) -> None:
        ii, jj = np.nonzero(mask0)
        self.top, self.left = int(ii.min()), int(jj.min())
        self.height, self.width = int(ii.max()) - self.top + 1, int(jj.max()) - self.left + 1
        self.colour = colour
        self.frame0 = frame0
        self.share = _box_mean(self.colour.probability(frame0), self.top, self.left, self.height, self.width)
        self.centre0_W = centre0_W

    def find(self, rgb: NDArray[np.uint8], depth_t: NDArray[np.float32], X: F, obs: Observation) -> tuple[F, float] | None:
        """The motion ``X_t`` (4x4, rotation of ``X`` held) that puts the object's frame-0
        centre at the found window, and the window's colour ratio; None when not found."""
        probability = self.colour.probability(rgb) * arrived(rgb, self.frame0)
        window = find_by_colour(probability, self.height, self.width, self.share)
        if window is None:
            return None
        top, left, ratio = window
        box = (slice(top, top + self.height), slice(left, left + self.width))
        pick = (probability[box] >= 0.5) & (depth_t[box] > 0)
        if pick.sum() < 3:
            return None
        ii, jj = np.nonzero(pick)
        uv = np.stack([jj + left, ii + top], 1).astype(float)
        points = back_project(uv, depth_t[box][pick], obs.intrinsics, obs.X_WC)
        moved = X.copy()
        moved[:3, 3] = np.median(points, axis=0) - X[:3, :3] @ self.centre0_W
        return moved, ratio


# --- render-and-compare against the object's geometry ---------------------------------------

ROTATION_STEPS_RAD = (0.35, 0.17, 0.087, 0.044)
TRANSLATION_STEPS_M = (0.02, 0.01, 0.005, 0.0025)
ANGLE_STEPS_RAD = (0.35, 0.17, 0.087, 0.044, 0.02)
CONTRADICTED = -0.05  # a flow estimate scoring under this is seen through: the object is not there


def _hinge_family(task: TaskSpec, obj: ObjectSpec) -> tuple[object, float, float] | None:
    """``(pose_at, low, high)`` for a hinged object: its ``X_WO`` ``(4, 4)`` at a hinge angle
    with the parent where the scene puts it (a lid on a box nobody carries), and the angle
    range (rad); None for other objects."""
    hinge = obj.attached
    if hinge is None:
        return None
    reference = {o.name: pose_to_matrix(np.asarray(o.pose, float)) for o in task.scene.objects}
    X_WP = initial_poses(task.scene)[hinge.parent]
    X_PO = np.linalg.inv(reference[hinge.parent]) @ reference[obj.name]

    def pose_at(angle: float) -> F:
        return X_WP @ hinge_transform(hinge, angle) @ X_PO

    return pose_at, float(hinge.range_rad[0]), float(hinge.range_rad[1])


class ShapeSearch:
    """Per-object state of the render-and-compare search (:mod:`model_fit`): the surface
    samples, the frame-0 colour model, ``X_WO0`` and the settings; for hinged objects the
    one-angle family (``pose_at``) and the last angle found."""

    def __init__(self, model: SurfaceModel, colour: ColourModel, X_WO0: F, tolerance_m: float, margin: float,
                 min_score: float, hinge: tuple[object, float, float] | None) -> None:
        self.model, self.colour, self.X_WO0 = model, colour, X_WO0
        self.tolerance_m, self.margin, self.min_score = tolerance_m, margin, min_score
        self.pose_at, self.low, self.high = hinge if hinge is not None else (None, 0.0, 0.0)
        self.coarse = model.every(3)
        self.reference_score = 1.0  # frame 0's score of X_WO0, set by the tracker
        self._angles: list[float] = []
        self._grid: tuple[F, F] | None = None

    def _angle_of(self, X_WO: F) -> float:
        """The hinge angle whose pose turns least from ``X_WO`` (search over the range)."""
        if self._grid is None:  # the same 91 poses every frame: made once
            angles = np.linspace(self.low, self.high, 91)
            self._grid = angles, np.stack([self.pose_at(a) for a in angles])[:, :3, :3]  # type: ignore[operator]
        grid, rotations = self._grid
        cos = (np.einsum("kij,ij->k", rotations, X_WO[:3, :3]) - 1.0) / 2.0
        return float(grid[int(np.argmax(cos))])

    def step(self, rgb: NDArray[np.uint8], depth_t: NDArray[np.float32], X: F, motions: list[F],
             visible: NDArray[np.bool_], obs: Observation, flow_strong: bool) -> tuple[F | None, float, bool]:
        """Check this frame's flow estimate ``X`` (motion, 4x4) against the geometry and search:
        every frame for a hinged part, else when flow is weak (``flow_strong`` false) or its
        pose scores under half of frame 0's score. Returns ``(X_t or None, score, contradicted)``: the searched motion
        when it scores at least ``min_score`` and (free objects) ``margin`` above the flow
        estimate; ``contradicted`` when the flow estimate is seen through and nothing better
        was found (the frame is then not tracked)."""
        probability = self.colour.probability(rgb)
        depth_t = cv2.medianBlur(np.ascontiguousarray(depth_t, np.float32), 5)  # per-pixel estimator noise

        def scorer(model: SurfaceModel):  # noqa: ANN202
            return lambda poses: pose_scores(poses, model, depth_t, probability, obs.depth, obs.intrinsics, obs.X_WC,
                                             self.tolerance_m)

        score, coarse = scorer(self.model), scorer(self.coarse)
        X_WO = X @ self.X_WO0
        flow = float(score(X_WO[None])[0])
        if self.pose_at is None and flow_strong and flow >= 0.5 * self.reference_score:
            if self.pose_at is not None:
                self._angles.append(self._angle_of(X_WO))
            return None, flow, False
        if self.pose_at is not None:
            starts = [self._angle_of(X_WO)]
            if self._angles:
                starts.append(self._angles[-1])
                if len(self._angles) > 1:
                    starts.append(2 * self._angles[-1] - self._angles[-2])
            angle, _ = search_angle(starts, self.pose_at, coarse, self.low, self.high, ANGLE_STEPS_RAD)  # type: ignore[arg-type]
            angle, value = search_angle([angle], self.pose_at, score, self.low, self.high, ANGLE_STEPS_RAD[-2:])  # type: ignore[arg-type]
            if value < self.min_score:
                return None, value, flow < CONTRADICTED
            self._angles.append(angle)
            return self.pose_at(angle) @ np.linalg.inv(self.X_WO0), value, False  # type: ignore[operator]
        starts = [X_WO, motions[-1] @ self.X_WO0]
        if len(motions) > 1 and visible[-1] and visible[-2]:
            velocity = motions[-1] @ np.linalg.inv(motions[-2])
            starts.append(velocity @ motions[-1] @ self.X_WO0)
        for heading in np.arange(4) * 0.25 * np.pi:  # coarse tilts about horizontal axes: a pour turns fast
            axis = np.array([np.cos(heading), np.sin(heading), 0.0])
            for angle in (-0.5 * np.pi, -0.25 * np.pi, 0.25 * np.pi, 0.5 * np.pi):
                turned = X_WO.copy()
                turned[:3, :3] = cv2.Rodrigues(axis * angle)[0] @ X_WO[:3, :3]
                starts.append(turned)
        found, value = search_pose(starts, score, ROTATION_STEPS_RAD, TRANSLATION_STEPS_M, coarse_score=coarse)
        if value < self.min_score or value < flow + self.margin:
            return None, value, flow < CONTRADICTED
        return found @ np.linalg.inv(self.X_WO0), value, False


# --- the tracker ----------------------------------------------------------------------------


class RigidFlowTracker:
    """RGB-D rigid object tracker (see the module docstring for the algorithm)."""

    def __init__(self, config: RigidFlowConfig | None = None) -> None:
        self.config = config or RigidFlowConfig()
        self._noise = 0.02  # relative per-pixel noise of the aligned video depth (set per video)
        self._surfaces: dict[str, SurfaceModel | None] = {}  # object spec (JSON) -> its surface samples

    def _names(self, task: TaskSpec) -> list[str]:
        scene = list(task.scene.object_names())
        if self.config.objects == "all":
            return scene
        wanted = list(task.targets) + (list(task.context) if self.config.objects == "targets_and_context" else [])
        return [n for n in dict.fromkeys(wanted) if n in scene]

    def track(self, video: Video, observation: Observation, task: TaskSpec) -> dict[str, ObjectTrack]:
        """Per tracked object its ``ObjectTrack`` in ``W`` (``T`` = ``video.num_frames``)."""
        cfg = self.config
        _check_calibration(video, observation)
        names = self._names(task)
        masks = first_frame_masks(observation, names)
        if video.depth is None and cfg.require_depth:
            raise BadInputError("rigid_flow: the video carries no depth and require_depth is set",
                                "add a depth_estimator stage or generate videos with depth")
        depth: NDArray[np.float32] | None = None
        if video.depth is not None:
            background = ~(observation.segmentation > 0)  # type: ignore[operator]
            a, b = align_depth(video.depth[0], observation.depth, background, cfg.align_samples, cfg.align_iterations)
            raw = np.asarray(video.depth, np.float32)
            depth = np.where(raw > 0, a * raw + b, 0.0).astype(np.float32)
            self._noise = depth_noise(depth[0], observation.depth, background)
        gray = np.stack([cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in video.frames])
        initial = initial_poses(task.scene)
        tracks: dict[str, ObjectTrack] = {}
        for index, name in enumerate(names):
            rng = np.random.default_rng([cfg.seed, index])
            X_WO0 = initial[name]
            colour = ColourModel.fit(video.frames[0], masks[name])  # frame 0's object colour, for every search
            shape = self._shape_model(task, name, X_WO0, video, masks[name], colour, depth, observation)
            motions, visible, confidence = self._track_object(video, gray, depth, observation, masks[name], rng, colour, shape)
            if cfg.appearance_check:
                # visibility and confidence only: the poses stay the flow's, which the tracking
                # benchmark finds closer to the truth than interpolating over the lost frames
                visible, confidence = appearance_check(video, depth, observation, masks[name], colour, motions, visible, confidence,
                                                       task.scene.table.height, cfg)
            poses = np.stack([matrix_to_pose(X @ X_WO0) for X in motions])
            poses = smooth_poses(poses, cfg.smoothing, cfg.rotation_smoothing)
            poses[:, 3:] = normalize_quat(poses[:, 3:])
            tracks[name] = ObjectTrack(poses_W=poses, visibility=visible, confidence=np.clip(confidence, 0.0, 1.0))
        return tracks

    def _shape_model(self, task: TaskSpec, name: str, X_WO0: F, video: Video, mask0: NDArray[np.bool_], colour: ColourModel,
                     depth: NDArray[np.float32] | None, obs: Observation) -> ShapeSearch | None:
        """The render-and-compare search for ``name``, or None when it is off, the video has
        no depth, or the scene's geometry of the object cannot be sampled."""
        cfg = self.config
        obj = next(o for o in task.scene.objects if o.name == name)
        if depth is None or cfg.model_search == "off" or (cfg.model_search == "hinged" and obj.attached is None):
            return None
        key = obj.model_dump_json()
        if key not in self._surfaces:
            try:
                self._surfaces[key] = surface_model(object_parts(obj), cfg.model_spacing_m, cfg.model_points)
            except Exception:  # noqa: BLE001 - an unreadable mesh: track by flow alone
                self._surfaces[key] = None
        model = self._surfaces[key]
        if model is None:
            return None
        z = depth[0][mask0 & (depth[0] > 0)]
        tolerance = max(cfg.model_tolerance_m, 1.5 * self._noise * float(np.median(z)) if len(z) else 0.0)
        search = ShapeSearch(model, colour, X_WO0, tolerance, cfg.model_margin, cfg.model_min_score, _hinge_family(task, obj))
        search.reference_score = float(pose_scores(X_WO0[None], model, cv2.medianBlur(depth[0], 5), colour.probability(video.frames[0]),
                                                   obs.depth, obs.intrinsics, obs.X_WC, tolerance)[0])
        return search

    # one object ------------------------------------------------------------------------------

    def _lk(self, a: NDArray[np.uint8], b: NDArray[np.uint8], pts: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        cfg = self.config
        params = dict(
            winSize=(cfg.lk_window_px, cfg.lk_window_px), maxLevel=cfg.lk_levels,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, cfg.lk_iterations, 0.01),
        )
        fwd, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, pts.reshape(-1, 1, 2), None, **params)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, fwd, None, **params)
        fwd, back = fwd.reshape(-1, 2), back.reshape(-1, 2)
        H, W = a.shape
        ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (np.linalg.norm(back - pts, axis=1) < cfg.fb_threshold_px)
        ok &= (fwd[:, 0] >= 0) & (fwd[:, 0] <= W - 1) & (fwd[:, 1] >= 0) & (fwd[:, 1] <= H - 1)
        return fwd, ok

    def _corners(self, image: NDArray[np.uint8], mask: NDArray[np.bool_], count: int) -> NDArray[np.float32]:
        cfg = self.config
        if count < 1 or not mask.any():
            return np.zeros((0, 2), np.float32)
        found = cv2.goodFeaturesToTrack(image, maxCorners=count, qualityLevel=cfg.quality_level,
                                        minDistance=cfg.min_distance_px, mask=mask.astype(np.uint8) * 255, blockSize=3)
        return np.zeros((0, 2), np.float32) if found is None else found.reshape(-1, 2).astype(np.float32)

    def _track_object(self, video: Video, gray: NDArray[np.uint8], depth: NDArray[np.float32] | None,
                      obs: Observation, mask0: NDArray[np.bool_], rng: np.random.Generator, colour: ColourModel,
                      shape: ShapeSearch | None = None) -> tuple[list[F], NDArray[np.bool_], F]:
        cfg = self.config
        K, X_WC = obs.intrinsics, obs.X_WC
        T = gray.shape[0]
        d0 = reference_depth(obs.depth, depth[0] if depth is not None else None, cfg.reference_depth_tolerance_m)
        if not np.any(mask0 & (d0 > 0)):
            raise BadInputError("rigid_flow: no depth inside an object's first-frame mask",
                                "the observation (and video) depth must cover the object")
        eroded = mask0
        if cfg.erode_px > 0:
            kernel = np.ones((2 * cfg.erode_px + 1,) * 2, np.uint8)
            e = cv2.erode(mask0.astype(np.uint8), kernel).astype(bool)
            eroded = e if e.sum() >= 4 else mask0
        pts = self._corners(gray[0], eroded, cfg.max_points)
        z0 = _sample_patch(d0, pts, cfg.depth_patch_px)
        pts = pts[z0 > 0]
        motions = [np.eye(4)]
        visible = np.zeros(T, bool)
        confidence = np.zeros(T)
        visible[0], confidence[0] = True, 1.0
        if len(pts) < max(cfg.min_inliers, 3):
            return self._track_template(video, depth, obs, mask0, d0, colour)
        P0 = back_project(pts, z0[z0 > 0], K, X_WC)
        n0 = len(pts)
        if shape is not None:  # the whole surface: faces hidden in frame 0 can be re-seeded when they turn up
            cloud_W = shape.model.points_O @ shape.X_WO0[:3, :3].T + shape.X_WO0[:3, 3]
        else:
            ii, jj = np.nonzero(mask0 & (d0 > 0))
            step = max(1, len(ii) // 4000)
            cloud_W = back_project(np.stack([jj, ii], 1)[::step].astype(float), d0[ii, jj][::step], K, X_WC)
        factor = 1.0 if depth is not None else cfg.no_depth_confidence
        reference = self._orb_reference(gray[0], mask0, d0, obs) if depth is not None and cfg.relocalize else None
        colour_search = ColourSearch(video.frames[0], mask0, colour, cloud_W.mean(axis=0))
        X = np.eye(4)
        for t in range(1, T):
            fitted = None
            if len(pts):
                pts, ok = self._lk(gray[t - 1], gray[t], pts)
                pts, P0 = pts[ok], P0[ok]
            if len(pts) >= 3:
                R_pred = X[:3, :3]
                if t >= 3 and visible[t - 1] and visible[t - 2]:  # constant angular velocity
                    R_pred = X[:3, :3] @ motions[-2][:3, :3].T @ X[:3, :3]
                fitted = self._fit(P0, pts, depth[t] if depth is not None else None, obs, rng, X, R_pred)
            if fitted is not None:
                X_new, keep, rms = fitted
                threshold = cfg.inlier_threshold_m if depth is not None else cfg.pnp_threshold_px
                if keep.sum() >= cfg.min_inliers:
                    X = X_new
                    visible[t] = True
                    confidence[t] = factor * min(1.0, keep.sum() / n0) * max(0.0, 1.0 - rms / threshold)
                    pts, P0 = pts[keep], P0[keep]
            if not visible[t] and reference is not None and depth is not None:
                found = self._relocalize(gray[t], depth[t], obs, reference, rng)
                if found is not None:
                    X, pts, P0, score = found
                    visible[t], confidence[t] = True, factor * score
            if not visible[t] and depth is not None and cfg.colour_redetect:
                moved = colour_search.find(video.frames[t], depth[t], X, obs)
                if moved is not None:  # its rotation is held; re-seeding puts points on it again
                    X, score = moved
                    pts, P0 = pts[:0], P0[:0]
                    visible[t], confidence[t] = True, factor * score
            if shape is not None and depth is not None:
                strong = visible[t] and fitted is not None and int(fitted[1].sum()) >= cfg.min_rotation_points
                X_model, score, contradicted = shape.step(video.frames[t], depth[t], X, motions, visible[:t], obs, strong)
                if X_model is not None:
                    P0 = P0 @ X[:3, :3].T + X[:3, 3]  # keep the points where they are: re-anchor them
                    P0 = (P0 - X_model[:3, 3]) @ X_model[:3, :3]
                    X = X_model
                    visible[t], confidence[t] = True, max(confidence[t], factor * score)
                elif contradicted:
                    visible[t], confidence[t] = False, 0.0
            motions.append(X.copy())
            if len(pts) < cfg.reseed_ratio * n0:
                pts, P0 = self._reseed(gray[t], depth[t] if depth is not None else None, obs, cloud_W, X, pts, P0)
        if cfg.fill_gaps:
            motions = fill_gaps(motions, visible)
        return motions, visible, confidence

    def _orb_reference(self, image: NDArray[np.uint8], mask: NDArray[np.bool_], d0: NDArray[np.float32],
                       obs: Observation) -> tuple[NDArray[np.float32], NDArray[np.uint8], F] | None:
        """ORB keypoints ``(n, 2)``, descriptors and frame-0 world points ``(n, 3)`` of the
        object (for re-detection after it is lost); None with too few."""
        cfg = self.config
        orb = cv2.ORB_create(nfeatures=cfg.relocalize_features, fastThreshold=5, edgeThreshold=15, patchSize=15)
        dilated = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8))
        keypoints, descriptors = orb.detectAndCompute(image, dilated * 255)
        if descriptors is None or len(keypoints) < cfg.relocalize_min_inliers:
            return None
        uv = np.array([k.pt for k in keypoints], np.float32)
        z = _sample_patch(d0, uv, cfg.depth_patch_px)
        ok = z > 0
        if ok.sum() < cfg.relocalize_min_inliers:
            return None
        return uv[ok], descriptors[ok], back_project(uv[ok], z[ok], obs.intrinsics, obs.X_WC)

    def _relocalize(self, image: NDArray[np.uint8], depth_t: NDArray[np.float32], obs: Observation,
                    reference: tuple[NDArray[np.float32], NDArray[np.uint8], F],
                    rng: np.random.Generator) -> tuple[F, NDArray[np.float32], F, float] | None:
        """Find the lost object anywhere in the frame: ORB matches (ratio test) of its frame-0
        keypoints, lifted with this frame's depth, and a 3-D RANSAC rigid fit refined on pixels
        and depth. Returns ``(X, pixels, reference points, score)`` with at least
        ``relocalize_min_inliers`` inliers, else None."""
        cfg = self.config
        _, ref_desc, ref_P = reference
        orb = cv2.ORB_create(nfeatures=4 * cfg.relocalize_features, fastThreshold=5, edgeThreshold=15, patchSize=15)
        keypoints, descriptors = orb.detectAndCompute(image, None)
        if descriptors is None or len(keypoints) < cfg.relocalize_min_inliers:
            return None
        pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(ref_desc, descriptors, k=2)
        good = [m[0] for m in pairs if len(m) == 2 and m[0].distance < 0.8 * m[1].distance]
        if len(good) < cfg.relocalize_min_inliers:
            return None
        uv = np.array([keypoints[m.trainIdx].pt for m in good], np.float32)
        P = ref_P[[m.queryIdx for m in good]]
        z = _sample_patch(depth_t, uv, cfg.depth_patch_px)
        ok = z > 0
        uv, P, z = uv[ok], P[ok], z[ok]
        if len(uv) < cfg.relocalize_min_inliers:
            return None
        Q = back_project(uv, z, obs.intrinsics, obs.X_WC)
        fit = ransac_rigid(P, Q, 4 * cfg.ransac_iterations, cfg.inlier_threshold_m, rng)
        if fit is None or fit[1].sum() < cfg.relocalize_min_inliers:
            return None
        X, inl, rms = fit
        sigma_z = np.maximum(1.25 * self._noise * z / (2 * cfg.depth_patch_px + 1), 1e-3)
        X = refine_rgbd(X, P[inl], uv[inl].astype(float), z[inl], sigma_z[inl], obs.intrinsics, obs.X_WC, cfg.pixel_sigma_px)
        moved = P @ X[:3, :3].T + X[:3, 3]
        proj, _ = project(moved, obs.intrinsics, obs.X_WC)
        inl = (np.linalg.norm(moved - Q, axis=1) < cfg.inlier_threshold_m) & (np.linalg.norm(proj - uv, axis=1) < cfg.reprojection_threshold_px)
        if inl.sum() < cfg.relocalize_min_inliers:
            return None
        score = min(1.0, inl.sum() / len(ref_P)) * max(0.0, 1.0 - rms / cfg.inlier_threshold_m)
        return X, uv[inl], P[inl], score

    def _fit(self, P0: F, pts: NDArray[np.float32], depth_t: NDArray[np.float32] | None, obs: Observation,
             rng: np.random.Generator, X_prev: F, R_pred: F) -> tuple[F, NDArray[np.bool_], float] | None:
        """Motion ``X`` (4x4, frame-0 world points -> frame-t world points), inlier mask over
        all points, and rms residual (m with depth, px with PnP). ``X_prev`` is the last
        frame's motion (its rotation is held with few inliers), ``R_pred`` (3x3) the predicted
        rotation the prior pulls toward."""
        cfg = self.config
        if depth_t is not None:
            z = _sample_patch(depth_t, pts, cfg.depth_patch_px)
            valid = z > 0
            if valid.sum() < 3:
                return None
            Q = back_project(pts[valid], z[valid], obs.intrinsics, obs.X_WC)
            fit = ransac_rigid(P0[valid], Q, cfg.ransac_iterations, cfg.inlier_threshold_m, rng)
            if fit is None:
                return None
            X, inl, rms = fit
            idx = np.flatnonzero(valid)
            sigma_z = np.maximum(1.25 * self._noise * z / (2 * cfg.depth_patch_px + 1), 1e-3)
            hold = inl.sum() < cfg.min_rotation_points
            if hold:  # the last rotation, and the translation that fits it best
                X = X_prev.copy()
                X[:3, 3] = np.mean(Q[inl] - P0[valid][inl] @ X[:3, :3].T, axis=0)
            sigma_rad = 1e-4 if hold else cfg.rotation_prior_rad

            def residuals(M: F) -> tuple[F, F]:
                moved = P0[valid] @ M[:3, :3].T + M[:3, 3]
                uv, _ = project(moved, obs.intrinsics, obs.X_WC)
                return np.linalg.norm(moved - Q, axis=1), np.linalg.norm(uv - pts[valid], axis=1)

            start = X
            start_rms = float(np.sqrt(np.mean(residuals(start)[0][inl] ** 2)))
            for _ in range(2):
                sel = idx[inl]
                X = refine_rgbd(X, P0[sel], pts[sel].astype(float), z[sel], sigma_z[sel], obs.intrinsics, obs.X_WC,
                                cfg.pixel_sigma_px, X_prev[:3, :3] if hold else R_pred, sigma_rad)
                res, reproj = residuals(X)
                if not np.all(np.isfinite(X)) or np.sqrt(np.mean(res[inl] ** 2)) > max(2.0 * start_rms, cfg.inlier_threshold_m):
                    X = start  # the refinement ran away (few points, a bad start): keep the 3-D fit
                    break
                new = (res < cfg.inlier_threshold_m) & (reproj < cfg.reprojection_threshold_px)
                if new.sum() < 3:
                    break
                inl = new
            res, _ = residuals(X)
            inl = inl & (res < cfg.inlier_threshold_m)
            if inl.sum() < 3:
                return None
            keep = np.zeros(len(pts), bool)
            keep[idx[inl]] = True
            return X, keep, float(np.sqrt(np.mean(res[inl] ** 2)))
        if len(pts) < 6:
            return None
        X_CW = np.linalg.inv(obs.X_WC)
        P0_C = P0 @ X_CW[:3, :3].T + X_CW[:3, 3]  # reference points in the camera frame
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            P0_C.astype(np.float64), pts.astype(np.float64), obs.intrinsics.K, None,
            iterationsCount=cfg.ransac_iterations, reprojectionError=cfg.pnp_threshold_px,
            flags=cv2.SOLVEPNP_ITERATIVE, useExtrinsicGuess=False,
        )
        if not ok or inl is None or len(inl) < 4:
            return None
        M = np.eye(4)
        M[:3, :3] = cv2.Rodrigues(rvec)[0]
        M[:3, 3] = tvec.ravel()
        keep = np.zeros(len(pts), bool)
        keep[inl.ravel()] = True
        proj, _ = cv2.projectPoints(P0_C[keep], rvec, tvec, obs.intrinsics.K, None)
        rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - pts[keep]) ** 2, axis=1))))
        return obs.X_WC @ M @ X_CW, keep, rms

    def _reseed(self, image: NDArray[np.uint8], depth_t: NDArray[np.float32] | None, obs: Observation, cloud_W: F,
                X: F, pts: NDArray[np.float32], P0: F) -> tuple[NDArray[np.float32], F]:
        """Add corners inside the propagated mask whose depth agrees with the propagated depth."""
        cfg = self.config
        K = obs.intrinsics
        H, W = image.shape
        uv, z = project(cloud_W @ X[:3, :3].T + X[:3, 3], K, obs.X_WC)
        good = np.isfinite(uv).all(axis=1)
        j = np.rint(uv[good, 0]).astype(int)
        i = np.rint(uv[good, 1]).astype(int)
        inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
        zimg = np.full((H, W), np.inf, np.float32)
        np.minimum.at(zimg, (i[inside], j[inside]), z[good][inside].astype(np.float32))
        zimg = cv2.erode(zimg, np.ones((5, 5), np.uint8))  # min-filter: closes the splat's holes
        mask = np.isfinite(zimg)
        if cfg.erode_px > 0:
            mask = cv2.erode(mask.astype(np.uint8), np.ones((2 * cfg.erode_px + 1,) * 2, np.uint8)).astype(bool)
        if len(pts):  # keep new corners off the existing ones
            taken = np.zeros((H, W), np.uint8)
            taken[np.clip(np.rint(pts[:, 1]).astype(int), 0, H - 1), np.clip(np.rint(pts[:, 0]).astype(int), 0, W - 1)] = 1
            r = max(int(cfg.min_distance_px), 1)
            mask &= ~cv2.dilate(taken, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))).astype(bool)
        new = self._corners(image, mask, cfg.max_points - len(pts))
        if len(new) == 0:
            return pts, P0
        z_pred = _sample(np.where(np.isfinite(zimg), zimg, 0).astype(np.float32), new)
        if depth_t is not None:
            z_new = _sample_patch(depth_t, new, cfg.depth_patch_px)
            ok = (z_new > 0) & (np.abs(z_new - z_pred) < cfg.reseed_depth_tolerance_m)
        else:
            z_new, ok = z_pred, z_pred > 0
        new, z_new = new[ok], z_new[ok]
        if len(new) == 0:
            return pts, P0
        X_inv = np.linalg.inv(X)
        Q = back_project(new, z_new, K, obs.X_WC)
        return np.concatenate([pts, new]), np.concatenate([P0, Q @ X_inv[:3, :3].T + X_inv[:3, 3]])

    def _track_template(self, video: Video, depth: NDArray[np.float32] | None, obs: Observation,
                        mask0: NDArray[np.bool_], d0: NDArray[np.float32], colour: ColourModel) -> tuple[list[F], NDArray[np.bool_], F]:
        """Translation-only fallback for objects with too few corners: match the mask's
        bounding box (grown by 3 px) of frame 0 in each frame (normalised squared difference)
        near the last match. A match counts only when its box holds at least half of frame 0's
        share of object-coloured pixels (:class:`ColourModel`); otherwise the box-sized window
        with the most object colour anywhere in the frame is taken when it has that share (a
        small object hidden in the hand and set down elsewhere is found again), else the frame
        is lost."""
        cfg = self.config
        K, X_WC = obs.intrinsics, obs.X_WC
        T = video.num_frames
        H, W = mask0.shape
        ii, jj = np.nonzero(mask0)
        top, left = max(ii.min() - 3, 0), max(jj.min() - 3, 0)
        bottom, right = min(ii.max() + 4, H), min(jj.max() + 4, W)
        template = np.ascontiguousarray(video.frames[0, top:bottom, left:right])
        valid0 = d0[ii, jj] > 0
        centre0 = np.array([[jj.mean(), ii.mean()]])
        p0 = back_project(centre0, np.array([np.median(d0[ii, jj][valid0])]), K, X_WC)[0]
        motions = [np.eye(4)]
        visible = np.zeros(T, bool)
        confidence = np.zeros(T)
        visible[0], confidence[0] = True, 1.0
        X = np.eye(4)
        factor = 1.0 if depth is not None else cfg.no_depth_confidence
        offset = np.zeros(2, int)  # (rows, columns) of the last match from the frame-0 box
        h, w = bottom - top, right - left
        colour_share = _box_mean(colour.probability(video.frames[0]), top, left, h, w)  # the frame-0 box's own
        for t in range(1, T):
            # search a window around the last match: a tiny template matches far-away clutter
            r0 = int(np.clip(top + offset[0] - cfg.template_search_px, 0, H - h))
            c0 = int(np.clip(left + offset[1] - cfg.template_search_px, 0, W - w))
            r1 = int(min(H, top + offset[0] + h + cfg.template_search_px))
            c1 = int(min(W, left + offset[1] + w + cfg.template_search_px))
            score = cv2.matchTemplate(np.ascontiguousarray(video.frames[t, r0:r1, c0:c1]), template, cv2.TM_SQDIFF_NORMED)
            best = float(score.min())
            v, u = np.unravel_index(int(np.argmin(score)), score.shape)
            probability = colour.probability(video.frames[t])
            found = best <= cfg.template_threshold and _box_mean(probability, r0 + v, c0 + u, h, w) >= 0.5 * colour_share
            sub = (_parabola(score[max(v - 1, 0):v + 2, u]), _parabola(score[v, max(u - 1, 0):u + 2])) if found else (0.0, 0.0)
            if not found:  # the match is not the object's colour: look for its colour anywhere in the frame
                window = find_by_colour(probability * arrived(video.frames[t], video.frames[0]), h, w, colour_share)
                if window is not None:
                    found, best = True, cfg.template_threshold * (1.0 - window[2])
                    r0, c0, v, u = 0, 0, window[0], window[1]
            if found:
                offset = np.array([r0 + v - top, c0 + u - left])
                di = offset[0] + sub[0]
                dj = offset[1] + sub[1]
                i1 = np.clip(np.rint(ii + di).astype(int), 0, H - 1)
                j1 = np.clip(np.rint(jj + dj).astype(int), 0, W - 1)
                zs = depth[t][i1, j1] if depth is not None else d0[ii, jj]
                zs = zs[zs > 0]
                if len(zs):
                    p = back_project(centre0 + [dj, di], np.array([np.median(zs)]), K, X_WC)[0]
                    X = np.eye(4)
                    X[:3, 3] = p - p0
                    visible[t] = True
                    confidence[t] = factor * (1.0 - best / cfg.template_threshold)
            motions.append(X.copy())
        return motions, visible, confidence
