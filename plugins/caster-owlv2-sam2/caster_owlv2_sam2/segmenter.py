"""The ``owlv2_sam2`` Segmenter: OWLv2 finds a box per object description, SAM 2 turns each
box into a mask.

1. **Queries.** One text query per object: its description (``"a yellow banana"``), or its
   name with spaces for underscores where the description is empty or just the name.
2. **Boxes.** OWLv2 (``Owlv2ForObjectDetection``) scores every one of its boxes (one per
   vision patch) against every query: ``sigmoid(logit)``. Pairs above ``box_threshold`` are
   taken greedily, best score first, each object one box and each box one object, so two
   objects never share a box and an object whose best box went to a likelier object takes its
   next best. An object left without a box gets an all-false mask.
3. **Masks.** SAM 2 (``Sam2Model``) takes all the boxes as prompts at once; of its three masks
   per box the one with the highest predicted IoU is kept, resized bilinearly from the low
   resolution (256 px for 1024 px models) to ``(H, W)`` and thresholded at 0.

The images are prepared here in torch, not with ``Owlv2Processor`` / ``Sam2Processor``'s image
processors: in transformers 5.27 ``Sam2ImageProcessor`` exists only with torchvision, and
``Owlv2ImageProcessor`` needs torchvision or scipy, none of which the models extra installs.
The steps are the processors' (OWLv2: scale to [0, 1], pad bottom and right to a square with 0,
resize to the model's square, CLIP-normalise; SAM 2: resize to the model's square, scale,
ImageNet-normalise; box corners scaled by ``size / W`` and ``size / H``), with the resize done
by ``torch.nn.functional.interpolate`` (bilinear, antialiased), and the means, deviations and
rescale factor read from the folder's ``preprocessor_config.json``. The text goes through the
folder's own tokenizer (``AutoTokenizer``), padded to OWLv2's query length (16 tokens; longer
descriptions are cut).

Same picture and names, same masks: nothing is sampled.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import MissingFileError, PluginLoadError
from caster_core.logs import get_logger
from caster_core.model_runtime import require_modules, resolve_device, resolve_dtype
from caster_core.types import Observation
from caster_owlv2_sam2.specs import INSTALL, OWLV2_HUB_ID, SAM2_HUB_ID, Owlv2Sam2Config

__all__ = ["Owlv2Sam2Segmenter", "assign_boxes", "check_model_folder", "owlv2_boxes_to_pixels", "query_texts"]

NAME = "owlv2_sam2"

# The image processors' defaults, used where a folder's preprocessor_config.json leaves them out.
_CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
_CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)

_MODELS = {
    # field: (what, accepted model types, hub id)
    "owlv2_path": ("OWLv2", ("owlv2",), OWLV2_HUB_ID),
    "sam2_path": ("SAM 2", ("sam2", "sam2_video"), SAM2_HUB_ID),
}


def _hint(field: str, folder: Path | str) -> str:
    _, _, hub_id = _MODELS[field]
    return (
        f"download {hub_id} on a machine that reaches the Hugging Face hub: "
        f"`hf download {hub_id} --local-dir {folder}` (`huggingface-cli download` before huggingface_hub 1.0), "
        f"then set {field} to that folder"
    )


def check_model_folder(folder: Path, field: str) -> dict[str, Any]:
    """Check ``folder`` holds the model ``field`` names (``owlv2_path`` or ``sam2_path``);
    returns its ``config.json``. Raises MissingFileError naming the folder, with a download hint."""
    what, model_types, _ = _MODELS[field]
    who = f"{NAME}: {field} {folder}"
    if not folder.is_dir():
        raise MissingFileError(f"{who} does not exist (a local {what} model folder is needed)", _hint(field, folder))
    if not (folder / "config.json").is_file():
        raise MissingFileError(f"{who} is incomplete: missing config.json", _hint(field, folder))
    try:
        config = json.loads((folder / "config.json").read_text())
    except ValueError as exc:
        raise MissingFileError(f"{who}: config.json does not parse ({exc})", _hint(field, folder)) from None
    if config.get("model_type") not in model_types:
        raise MissingFileError(
            f"{who} holds a {config.get('model_type')!r} model, not {' or '.join(model_types)}",
            f"point {field} at a {what} folder (e.g. {_MODELS[field][2]})",
        )
    missing = [] if any(p.suffix in (".safetensors", ".bin") for p in folder.iterdir()) else ["weights (*.safetensors)"]
    if field == "owlv2_path" and not (
        (folder / "tokenizer.json").is_file() or ((folder / "vocab.json").is_file() and (folder / "merges.txt").is_file())
    ):
        missing.append("tokenizer (tokenizer.json, or vocab.json and merges.txt)")
    if missing:
        raise MissingFileError(f"{who} is incomplete: missing {', '.join(missing)}", _hint(field, folder))
    return config


def _image_settings(folder: Path, mean: Sequence[float], std: Sequence[float]) -> tuple[float, tuple[float, ...], tuple[float, ...]]:
    """rescale factor, mean and std from ``preprocessor_config.json`` (the defaults where absent)."""
    path = folder / "preprocessor_config.json"
    data: dict[str, Any] = {}
    if path.is_file():
        try:
            data = json.loads(path.read_text())
        except ValueError as exc:
            raise MissingFileError(f"{NAME}: {path} does not parse ({exc})", "download the model folder again") from None
    return float(data.get("rescale_factor", 1 / 255)), tuple(data.get("image_mean", mean)), tuple(data.get("image_std", std))


def query_texts(objects: Mapping[str, str]) -> list[str]:
    """One OWLv2 query per object: its description, or its name with spaces where the
    description is empty or the name itself."""
    queries = []
    for name, description in objects.items():
        text = " ".join(str(description or "").split())
        queries.append(name.replace("_", " ") if not text or text == name else text)
    return queries


def assign_boxes(scores: NDArray[np.floating], threshold: float) -> list[int | None]:
    """Greedy one-to-one matching of boxes to objects.

    ``scores`` ``(N, M)``: box ``n``'s score for object ``m``. Pairs with a score above
    ``threshold`` are taken best first (ties: lower object, then lower box index), each box and
    each object at most once. Returns each object's box index, or None.
    """
    scores = np.asarray(scores, dtype=np.float64)
    boxes, objects = scores.shape
    chosen: list[int | None] = [None] * objects
    n, m = np.nonzero(scores > threshold)
    order = np.lexsort((n, m, -scores[n, m]))  # last key first: score descending, then object, then box
    taken: set[int] = set()
    for i in order:
        box, obj = int(n[i]), int(m[i])
        if chosen[obj] is None and box not in taken:
            chosen[obj] = box
            taken.add(box)
    return chosen


def owlv2_boxes_to_pixels(boxes: NDArray[np.floating], height: int, width: int) -> NDArray[np.float64]:
    """OWLv2's ``(N, 4)`` ``(cx, cy, w, h)`` boxes, relative to the padded square picture, as
    ``(x0, y0, x1, y1)`` pixels of the ``(height, width)`` picture, clipped to it."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    side = max(height, width)  # the picture was padded at the bottom and right to a square
    cx, cy, w, h = (boxes[:, i] * side for i in range(4))
    corners = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    corners[:, 0::2] = np.clip(corners[:, 0::2], 0.0, width)
    corners[:, 1::2] = np.clip(corners[:, 1::2], 0.0, height)
    return corners


class Owlv2Sam2Segmenter:
    """OWLv2 boxes, SAM 2 masks; both models are loaded once, at build, from local folders."""

    def __init__(self, config: Owlv2Sam2Config) -> None:
        require_modules(NAME, ("torch", "transformers"), INSTALL)
        self.config = config
        self.log = get_logger(plugin=NAME)
        self.owlv2_folder = Path(config.owlv2_path).expanduser()
        self.sam2_folder = Path(config.sam2_path).expanduser()
        check_model_folder(self.owlv2_folder, "owlv2_path")
        sam2_config = check_model_folder(self.sam2_folder, "sam2_path")

        from transformers import AutoTokenizer, Owlv2ForObjectDetection, Sam2Model
        from transformers.utils import logging

        self.device = resolve_device(NAME, config.device)
        self.dtype = resolve_dtype(config.dtype, self.device)
        logging.disable_progress_bar()
        self.tokenizer = self._load("owlv2_path", lambda: AutoTokenizer.from_pretrained(self.owlv2_folder, local_files_only=True))
        self.owlv2 = self._load(
            "owlv2_path", lambda: Owlv2ForObjectDetection.from_pretrained(self.owlv2_folder, local_files_only=True, dtype=self.dtype)
        )
        self.sam2 = self._load("sam2_path", lambda: Sam2Model.from_pretrained(self.sam2_folder, local_files_only=True, dtype=self.dtype))
        self.owlv2.to(self.device).eval()
        self.sam2.to(self.device).eval()
        self.owlv2_size = int(self.owlv2.config.vision_config.image_size)
        self.query_tokens = int(self.owlv2.config.text_config.max_position_embeddings)
        self.owlv2_image = _image_settings(self.owlv2_folder, _CLIP_MEAN, _CLIP_STD)
        self.sam2_size = int(self.sam2.config.prompt_encoder_config.image_size)
        self.sam2_image = _image_settings(self.sam2_folder, _IMAGENET_MEAN, _IMAGENET_STD)
        self.log.debug(
            "models loaded", owlv2=str(self.owlv2_folder), owlv2_px=self.owlv2_size, sam2=str(self.sam2_folder),
            sam2_type=sam2_config.get("model_type"), sam2_px=self.sam2_size, device=self.device, dtype=str(self.dtype),
        )

    def _load(self, field: str, load: Any) -> Any:
        folder = getattr(self.config, field)
        try:
            return load()
        except Exception as exc:  # noqa: BLE001 - a broken or foreign folder: all end here
            raise PluginLoadError(
                f"{NAME}: the {_MODELS[field][0]} model in {folder} does not load: {type(exc).__name__}: {exc}", _hint(field, folder)
            ) from exc

    # --- the two models --------------------------------------------------------------------

    def _pixels(self, rgb: NDArray[np.uint8], size: int, settings: tuple[float, tuple[float, ...], tuple[float, ...]], pad: bool) -> Any:
        """``(1, 3, size, size)`` model input: scaled, padded to a square (OWLv2), resized, normalised."""
        import torch
        import torch.nn.functional as F

        rescale, mean, std = settings
        image = torch.from_numpy(np.array(rgb, dtype=np.uint8)).permute(2, 0, 1)[None].to(torch.float32) * rescale
        if pad:
            height, width = rgb.shape[:2]
            side = max(height, width)
            image = F.pad(image, (0, side - width, 0, side - height), value=0.0)
        image = F.interpolate(image, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
        image = (image - torch.tensor(mean).view(1, 3, 1, 1)) / torch.tensor(std).view(1, 3, 1, 1)
        return image.to(self.device, self.dtype)

    def _boxes(self, rgb: NDArray[np.uint8], queries: list[str]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """OWLv2's scores ``(N, M)`` (box, query) and its boxes ``(N, 4)`` in pixels."""
        import torch

        tokens = self.tokenizer(queries, padding="max_length", max_length=self.query_tokens, truncation=True, return_tensors="pt")
        full = tokens["attention_mask"].sum(dim=1) >= self.query_tokens  # cut, or just fitting
        long = [q for q, f in zip(queries, full.tolist()) if f and len(self.tokenizer.tokenize(q)) + 2 > self.query_tokens]
        if long:
            self.log.warning("descriptions longer than OWLv2's query are cut", tokens=self.query_tokens, descriptions=long)
        with torch.inference_mode():
            out = self.owlv2(
                input_ids=tokens["input_ids"].to(self.device),
                attention_mask=tokens["attention_mask"].to(self.device),
                pixel_values=self._pixels(rgb, self.owlv2_size, self.owlv2_image, pad=True),
            )
            scores = torch.sigmoid(out.logits[0].float()).cpu().numpy()
            boxes = out.pred_boxes[0].float().cpu().numpy()
        height, width = rgb.shape[:2]
        return scores.astype(np.float64), owlv2_boxes_to_pixels(boxes, height, width)

    def _masks(self, rgb: NDArray[np.uint8], boxes: NDArray[np.float64]) -> NDArray[np.bool_]:
        """SAM 2's best mask ``(K, H, W)`` for each of the ``(K, 4)`` pixel boxes."""
        import torch
        import torch.nn.functional as F

        height, width = rgb.shape[:2]
        scale = np.array([self.sam2_size / width, self.sam2_size / height] * 2)
        prompts = torch.from_numpy(boxes * scale)[None].to(self.device, self.dtype)  # (1, K, 4), the model's pixels
        with torch.inference_mode():
            out = self.sam2(pixel_values=self._pixels(rgb, self.sam2_size, self.sam2_image, pad=False), input_boxes=prompts, multimask_output=True)
            logits = out.pred_masks[0].float()  # (K, 3, h, w)
            best = out.iou_scores[0].float().argmax(dim=-1)  # (K,)
            chosen = logits[torch.arange(logits.shape[0], device=logits.device), best]  # (K, h, w)
            resized = F.interpolate(chosen[:, None], size=(height, width), mode="bilinear", align_corners=False)[:, 0]
            return (resized > 0).cpu().numpy()

    # --- the protocol ----------------------------------------------------------------------

    def segment(self, observation: Observation, objects: Mapping[str, str]) -> dict[str, NDArray[np.bool_]]:
        rgb = np.asarray(observation.rgb)
        height, width = rgb.shape[:2]
        names = list(objects)
        masks = {name: np.zeros((height, width), dtype=bool) for name in names}
        if not names:
            return masks
        scores, boxes = self._boxes(rgb, query_texts(objects))
        chosen = assign_boxes(scores, self.config.box_threshold)
        found = [(name, box) for name, box in zip(names, chosen) if box is not None]
        self.log.debug("boxes", found={
            name: (round(float(scores[box, i]), 3), boxes[box].round(1).tolist())
            for i, (name, box) in enumerate(zip(names, chosen)) if box is not None
        })
        if found:
            predicted = self._masks(rgb, boxes[[box for _, box in found]])
            for (name, _), mask in zip(found, predicted):
                masks[name] = np.ascontiguousarray(mask, dtype=bool)
        missing = [name for name, box in zip(names, chosen) if box is None]
        if missing:
            self.log.info("no OWLv2 box above box_threshold: all-false masks", box_threshold=self.config.box_threshold, objects=missing)
        return masks
