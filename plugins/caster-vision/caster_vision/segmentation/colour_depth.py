"""The ``colour_depth`` Segmenter: objects are what stands on the table, told apart by depth
edges and by the colours their descriptions name. No model, no weights.

1. The table plane by RANSAC from the depth; foreground = pixels more than ``min_height_m``
   above it, away from the robot's base (W is the robot base frame) and below ``max_height_m``.
2. Regions: the foreground cut at depth jumps, then split by which described colour each
   pixel is nearest to (pixels near none form their own class).
3. Each object takes, in order of best match first, the unclaimed region whose mean colour is
   nearest to one of its colours (place words break ties between look-alikes); an object
   without colour words takes the largest region left. Adjacent regions of the object's own
   colours join it; holes inside its outline (a bowl's floor) are filled.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.logs import get_logger
from caster_core.pointclouds import depth_jumps, pixel_points_W, table_plane
from caster_core.types import Observation
from caster_vision.segmentation.colours import Description, colour_distance, parse
from caster_vision.specs import ColourDepthConfig

Mask = NDArray[np.bool_]


@dataclass(frozen=True)
class _Region:
    mask: Mask
    colour_class: int  # index into the prototype list, -1 = near none
    mean_rgb: NDArray[np.float64]
    centre_uv: tuple[float, float]
    pixels: int
    height_m: float  # how high it stands above the table (95th percentile)


def _fill_small_holes(depth: NDArray[np.float32], largest_px: int) -> NDArray[np.float32]:
    """Depth with holes (0) of at most ``largest_px`` pixels filled from their surroundings
    (cv2.inpaint); larger unknown areas (beyond the table, the sky) stay 0."""
    unknown = (depth <= 0) | ~np.isfinite(depth)
    if largest_px <= 0 or not unknown.any():
        return depth
    count, labels, stats, _ = cv2.connectedComponentsWithStats(unknown.astype(np.uint8), connectivity=8)
    small = np.zeros(count, bool)
    small[1:] = stats[1:, cv2.CC_STAT_AREA] <= largest_px
    holes = small[labels] & unknown
    if not holes.any():
        return depth
    filled = cv2.inpaint(np.where(unknown, 0, depth).astype(np.float32), holes.astype(np.uint8), 3, cv2.INPAINT_TELEA)
    return np.where(holes, filled, depth).astype(np.float32)


class ColourDepthSegmenter:
    """Masks from depth above the table and colour words; see the module docstring."""

    def __init__(self, config: ColourDepthConfig) -> None:
        self.config = config
        self.log = get_logger(plugin="colour_depth")
        self._shading = (config.darkest_shading, config.brightest_shading)

    def segment(self, observation: Observation, objects: Mapping[str, str]) -> Mapping[str, Mask]:
        H, W = observation.rgb.shape[:2]
        empty = {name: np.zeros((H, W), bool) for name in objects}
        cut = self._foreground(observation)
        if cut is None:
            return empty
        foreground, jump, height, depth = cut
        described = {name: parse(text) for name, text in objects.items()}
        prototypes = [(name, c) for name, d in described.items() for c in d.colours_rgb]
        regions = self._regions(foreground & ~jump, height, observation.rgb, np.array([c for _, c in prototypes]).reshape(-1, 3))
        masks = self._assign(regions, described, prototypes, depth)
        claimed = np.zeros((H, W), np.int32)
        for mask in masks.values():
            claimed += mask
        return {name: self._finish(masks[name], foreground, height, depth, (claimed - masks[name]) > 0) if name in masks
                else empty[name] for name in objects}

    # --- steps -------------------------------------------------------------------------------

    def _foreground(self, observation: Observation) -> tuple[Mask, Mask, NDArray[np.float64], NDArray[np.float32]] | None:
        """Pixels standing on the table, pixels at depth jumps, the height ``(H, W)`` (m) above
        the table (NaN without depth) and the depth with its small holes filled; None when
        there is no table in the picture."""
        c = self.config
        depth = _fill_small_holes(observation.depth, c.fill_holes_px)
        points = pixel_points_W(replace(observation, depth=depth))
        try:
            plane, _ = table_plane(points, c.plane_threshold_m, c.plane_iterations, seed=0)
        except BadInputError as exc:
            self.log.warning("no table plane in the picture: every mask is empty", reason=str(exc))
            return None
        with np.errstate(invalid="ignore"):
            height = plane.height(points)
            radial = np.hypot(points[..., 0], points[..., 1])
            foreground = (height > c.min_height_m) & (height < c.max_height_m) & (radial > c.robot_base_radius_m)
        # a filled hole stands on the table only inside what does: filled from noisy table
        # depth, a hole on the table can rise above min_height_m as a whole blob
        filled = (depth > 0) & ~(observation.depth > 0)
        window = np.ones((2 * c.join_px + 5,) * 2, np.uint8)
        foreground &= ~filled | (cv2.dilate((foreground & ~filled).astype(np.uint8), window) > 0)
        jump = depth_jumps(depth, c.depth_jump_m)
        return foreground, jump, height, depth

    def _regions(self, foreground: Mask, height: NDArray[np.float64], rgb: NDArray[np.uint8],
                 prototypes: NDArray[np.float64]) -> list[_Region]:
        """Connected pieces of the foreground, one colour class each."""
        c = self.config
        classes = np.full(foreground.shape, -1, np.int32)
        if len(prototypes):
            distance = colour_distance(rgb[foreground], prototypes, c.lightness_weight, self._shading)
            nearest = distance.argmin(axis=1)
            nearest[distance.min(axis=1) > c.max_colour_distance] = -1
            classes[foreground] = nearest
        regions: list[_Region] = []
        rows, cols = np.mgrid[0 : foreground.shape[0], 0 : foreground.shape[1]]
        for k in np.unique(classes[foreground]):
            count, labels = cv2.connectedComponents((foreground & (classes == k)).astype(np.uint8), connectivity=4)
            for i in range(1, count):
                mask = labels == i
                n = int(mask.sum())
                if n >= c.min_region_px:
                    regions.append(_Region(mask=mask, colour_class=int(k), mean_rgb=rgb[mask].astype(float).mean(axis=0),
                                           centre_uv=(float(cols[mask].mean()), float(rows[mask].mean())), pixels=n,
                                           height_m=float(np.nanpercentile(height[mask], 95))))
        return regions

    def _assign(self, regions: list[_Region], described: Mapping[str, Description],
                prototypes: list[tuple[str, NDArray[np.float64]]], depth: NDArray[np.float32]) -> dict[str, Mask]:
        """Greedy best-match-first assignment of regions to objects, each region to one object."""
        c = self.config
        if not regions:
            return {}
        size = np.array([r.pixels for r in regions], float)
        means = np.stack([r.mean_rgb for r in regions])
        names = list(described)
        cost = np.full((len(names), len(regions)), np.inf)
        for i, name in enumerate(names):
            d = described[name]
            if d.has_colour:
                # a region's mean is never as dark as its darkest pixels: a narrower shading
                # range keeps a dark region from passing for a dark shade of any colour
                colour = colour_distance(means, d.colours_rgb, c.lightness_weight,
                                         (c.region_darkest_shading, c.brightest_shading)).min(axis=1)
                # among regions of its colour, an object is more likely the big one than a speck
                cost[i] = np.where(colour <= c.max_region_distance, colour + c.size_weight * (1.0 - np.sqrt(size / size.max())), np.inf)
            else:
                cost[i] = c.max_colour_distance * (1.0 - 0.5 * size / size.max())  # the largest region left
            cost[i] += self._place_cost(d, regions, depth.shape)
        similar = self._similar_classes(np.array([colour for _, colour in prototypes]).reshape(-1, 3))
        masks: dict[str, Mask] = {}
        taken: set[int] = set()
        while np.isfinite(cost).any():
            i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
            own = {k for k, (owner, _) in enumerate(prototypes) if owner == names[i]}
            joins = {k for k in range(len(prototypes)) if any(similar[k, o] for o in own)} | ({-1} if not own else set())
            masks[names[i]] = self._grow(regions, int(j), joins, taken, depth)
            cost[i, :] = np.inf
            cost[:, sorted(taken)] = np.inf
        return masks

    def _similar_classes(self, prototypes: NDArray[np.float64]) -> NDArray[np.bool_]:
        """``(C, C)``: colour classes one shading apart (a 'dark green' and a 'green'), which
        pixels of one object fall into alike."""
        if not len(prototypes):
            return np.zeros((0, 0), bool)
        distance = colour_distance(prototypes, prototypes, self.config.lightness_weight, self._shading)
        return (distance <= 0.5 * self.config.max_colour_distance) | (distance.T <= 0.5 * self.config.max_colour_distance)

    def _place_cost(self, d: Description, regions: list[_Region], shape: tuple[int, int]) -> NDArray[np.float64]:
        """Place and size words' preference: up to ``place_weight`` each for the region farthest
        from where (or how tall, how big) the description puts the object."""
        cost = np.zeros(len(regions))
        for axis, sign in d.places:
            where = np.array([r.centre_uv[axis] for r in regions]) / shape[1 - axis]
            cost += self.config.place_weight * (where if sign > 0 else 1.0 - where)
        for what, sign in d.sizes:
            value = np.array([r.height_m if what == "height" else r.pixels for r in regions], float)
            spread = value.max() - value.min()
            share = (value - value.min()) / spread if spread > 0 else np.zeros(len(regions))
            cost += self.config.place_weight * (1.0 - share if sign > 0 else share)
        return cost

    def _grow(self, regions: list[_Region], first: int, joins: set[int], taken: set[int], depth: NDArray[np.float32]) -> Mask:
        """Region ``first`` and the unclaimed regions of the classes in ``joins`` within
        ``join_px`` of it in the picture where both are at about the same depth (a depth hole
        or edge may part one object's regions; a depth step parts two objects)."""
        c = self.config
        mask = regions[first].mask.copy()
        taken.add(first)
        kernel = np.ones((2 * c.join_px + 1, 2 * c.join_px + 1), np.uint8)
        grown = True
        while grown:
            grown = False
            near = cv2.dilate(mask.astype(np.uint8), kernel) > 0
            for j, region in enumerate(regions):
                if j in taken or region.colour_class not in joins or not (region.mask & near).any():
                    continue
                theirs = depth[region.mask & near]
                ours = depth[mask & (cv2.dilate(region.mask.astype(np.uint8), kernel) > 0)]
                theirs, ours = theirs[theirs > 0], ours[ours > 0]
                if len(theirs) and len(ours) and abs(float(np.median(theirs)) - float(np.median(ours))) <= c.depth_jump_m:
                    mask |= region.mask
                    taken.add(j)
                    grown = True
        return mask

    def _finish(self, mask: Mask, foreground: Mask, height: NDArray[np.float64], depth: NDArray[np.float32],
                others: Mask) -> Mask:
        """Take back the depth-edge pixels along the outline that lie at the object's depth,
        close small gaps and fill the holes inside the outline (a bowl's floor; the outline
        closed over depth holes first), never below the table nor onto another object's
        regions (a knob on a lid)."""
        c = self.config
        kernel = np.ones((3, 3), np.uint8)
        far = np.float32(1e6)
        for _ in range(2):
            inside = np.where(mask, depth, 0).astype(np.float32)
            nearest = cv2.dilate(inside, kernel)  # deepest masked neighbour
            shallowest = -cv2.dilate(np.where(mask, -depth, -far).astype(np.float32), kernel)
            ring = (cv2.dilate(mask.astype(np.uint8), kernel) > 0) & foreground & ~mask & ~others
            at_depth = (depth >= shallowest - c.depth_jump_m) & (depth <= nearest + c.depth_jump_m)
            mask = mask | (ring & at_depth)
        closed = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0
        size = c.outline_close_px
        outline = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((size, size), np.uint8))
        outside = np.pad(outline, 1)
        cv2.floodFill(outside, None, (0, 0), 1)
        holes = outside[1:-1, 1:-1] == 0
        with np.errstate(invalid="ignore"):
            below = height < -c.plane_threshold_m
        return ((closed | holes) & (~below | mask) & ~others) | mask
