"""``owlv2_sam2`` on tiny OWLv2 and SAM 2 models built in code, saved with save_pretrained and
loaded from those folders on the CPU (:mod:`caster_owlv2_sam2.tiny`): the contract suite, the
mechanics (queries, one box per object, masks of the picture's size, the threshold), errors, the
listing. The tiny models' masks are noise: nothing here measures quality."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from caster_core.errors import ConfigError, MissingFileError, PluginLoadError
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.fixtures import TINY_DESCRIPTIONS, tiny_scene
from caster_core.testing.hidden import caster_without
from caster_core.testing.synthetic import render_scene
from caster_core.types import CameraIntrinsics, Observation
from caster_owlv2_sam2.segmenter import assign_boxes, owlv2_boxes_to_pixels, query_texts
from caster_owlv2_sam2.specs import OWLV2_SAM2

REPO = Path(__file__).resolve().parents[3]
EXTRA = "needs caster-owlv2-sam2[models]: the full set-up (requirements/full.txt)"


def _need_models() -> None:
    pytest.importorskip("torch", reason=EXTRA)
    pytest.importorskip("transformers", reason=EXTRA)


# --- without the models ---------------------------------------------------------------------


def test_queries_are_descriptions_or_names_with_spaces():
    objects = {"banana": "a yellow  banana", "glass_left": "glass_left", "sugar_box": "", "mug": "mug"}
    assert query_texts(objects) == ["a yellow banana", "glass left", "sugar box", "mug"]


def test_boxes_go_best_score_first_one_object_each():
    scores = np.array([  # boxes x objects
        [0.9, 0.8, 0.05],
        [0.3, 0.7, 0.05],
        [0.2, 0.05, 0.05],
    ])
    # object 0 takes box 0 (0.9); object 1's best box is gone, it takes box 1 (0.7);
    # object 2 has nothing above the threshold
    assert assign_boxes(scores, 0.1) == [0, 1, None]
    # object 1's second best is under the threshold: it gets nothing, not a shared box
    assert assign_boxes(scores, 0.75) == [0, None, None]
    assert assign_boxes(scores, 0.9) == [None, None, None]  # strictly above
    # equal scores: the earlier object first, then the lower box; never one box twice
    tied = np.full((3, 3), 0.5)
    assert assign_boxes(tied, 0.1) == [0, 1, 2]
    assert assign_boxes(np.full((2, 3), 0.5), 0.1) == [0, 1, None]
    assert assign_boxes(np.zeros((0, 2)), 0.1) == [None, None]


def test_owlv2_boxes_are_relative_to_the_padded_square():
    # a 40 x 100 picture is padded to 100 x 100 at the bottom: y scales by 100, not 40
    boxes = np.array([[0.5, 0.2, 0.2, 0.2], [0.95, 0.5, 0.3, 0.4]])
    pixels = owlv2_boxes_to_pixels(boxes, height=40, width=100)
    np.testing.assert_allclose(pixels[0], [40, 10, 60, 30])
    np.testing.assert_allclose(pixels[1], [80, 30, 100, 40])  # clipped to the picture


def test_config_needs_both_folders_and_a_known_device():
    with pytest.raises(ConfigError, match="owlv2_path"):
        OWLV2_SAM2.validate_config({"sam2_path": "/models/sam2"})
    with pytest.raises(ConfigError, match="device"):
        OWLV2_SAM2.validate_config({"owlv2_path": "a", "sam2_path": "b", "device": "tpu"})
    config = OWLV2_SAM2.validate_config({"owlv2_path": "a", "sam2_path": "b"})
    assert (config.box_threshold, config.device, config.dtype) == (0.1, "cpu", "auto")


# --- on the tiny models ---------------------------------------------------------------------


# The same suite as `caster plugins check --all`, which CI (.ci/run) runs for every installed plugin: slow here, so
# the default run does not run it twice.
@pytest.mark.slow
@parametrize_with_contracts(OWLV2_SAM2)
def test_contract(contract):
    _need_models()
    contract()


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    _need_models()
    from caster_owlv2_sam2.tiny import save_tiny_owlv2, save_tiny_sam2

    root = tmp_path_factory.mktemp("owlv2_sam2")
    return save_tiny_owlv2(root / "owlv2"), save_tiny_sam2(root / "sam2")


@pytest.fixture(scope="module")
def segmenter(folders):
    return _build(folders)


def _build(folders, **overrides):
    owlv2, sam2 = folders
    return OWLV2_SAM2.create({"owlv2_path": str(owlv2), "sam2_path": str(sam2), "device": "cpu", **overrides})


def _picture(width: int = 64, height: int = 48, seed: int = 2) -> Observation:
    rng = np.random.default_rng(seed)
    return Observation(
        rgb=rng.integers(0, 255, size=(height, width, 3), dtype=np.uint8),
        depth=np.ones((height, width), np.float32),
        intrinsics=CameraIntrinsics(fx=50.0, fy=50.0, cx=width / 2, cy=height / 2, width=width, height=height),
        X_WC=np.eye(4),
    )


def test_tiny_detector_finds_known_words_only(segmenter):
    # the tiny OWLv2's text path is set by hand (tiny.py): queries of known words score ~1 on
    # every box, any other word under 0.01, so the mechanics below are deterministic to test
    observation = render_scene(tiny_scene(), "front", texture_seed=0)
    queries = ["a red block", "block", "the blue mug", "a green giraffe", "a red cup"]
    scores, boxes = segmenter._boxes(observation.rgb, queries)
    assert scores.shape == (64, 5) and boxes.shape == (64, 4)
    assert (scores[:, :3] > 0.99).all() and (scores[:, 3:] < 0.01).all()


def test_found_box_becomes_a_mask_of_the_pictures_size(segmenter):
    for width, height in ((64, 48), (50, 30), (40, 70)):
        observation = _picture(width, height)
        masks = segmenter.segment(observation, {"block": "a red block"})
        scores, boxes = segmenter._boxes(observation.rgb, ["a red block"])
        box = assign_boxes(scores, 0.1)[0]
        assert box is not None
        mask = masks["block"]
        assert mask.dtype == np.bool_ and mask.shape == (height, width)
        # the mask is SAM 2's (best of three) for that very box, resized and thresholded
        np.testing.assert_array_equal(mask, segmenter._masks(observation.rgb, boxes[[box]])[0])


def test_object_under_the_threshold_gets_an_all_false_mask(segmenter, folders):
    observation = render_scene(tiny_scene(), "front", texture_seed=0)
    masks = segmenter.segment(observation, {"block": "a red block", "giraffe": "a green giraffe"})
    assert masks["giraffe"].shape == observation.rgb.shape[:2] and not masks["giraffe"].any()
    strict = _build(folders, box_threshold=1.0)  # no score is above 1: nothing is found
    for name, mask in strict.segment(observation, TINY_DESCRIPTIONS).items():
        assert mask.shape == observation.rgb.shape[:2] and not mask.any(), name
    assert segmenter.segment(observation, {}) == {}


def test_two_objects_never_share_a_box(segmenter, monkeypatch):
    # three objects with the same words: the same scores on every box, yet three boxes
    prompted = []
    original = segmenter._masks

    def record(rgb, boxes):
        prompted.append(np.array(boxes))
        return original(rgb, boxes)

    monkeypatch.setattr(segmenter, "_masks", record)
    observation = render_scene(tiny_scene(), "front", texture_seed=0)
    objects = {"block_a": "a red block", "block_b": "a red block", "block": "block", "giraffe": "a green giraffe"}
    masks = segmenter.segment(observation, objects)
    assert sorted(masks) == sorted(objects) and not masks["giraffe"].any()
    (boxes,) = prompted
    scores, all_boxes = segmenter._boxes(observation.rgb, query_texts(objects))
    chosen = assign_boxes(scores, 0.1)
    assert chosen[3] is None and len(set(chosen[:3])) == 3
    np.testing.assert_array_equal(boxes, all_boxes[chosen[:3]])


def test_same_picture_same_masks_from_a_fresh_instance(segmenter, folders):
    observation = _picture(50, 30, seed=5)
    objects = {**TINY_DESCRIPTIONS, "giraffe": "a green giraffe"}
    first = segmenter.segment(observation, objects)
    again = _build(folders).segment(observation, objects)
    assert all(np.array_equal(first[name], again[name]) for name in objects)
    assert any(first[name].any() for name in TINY_DESCRIPTIONS)  # SAM 2 did run


def test_missing_incomplete_and_wrong_folders_are_named(tmp_path, folders):
    _need_models()
    owlv2, sam2 = folders
    missing = tmp_path / "owlv2-base-patch16-ensemble"
    with pytest.raises(MissingFileError) as info:
        OWLV2_SAM2.create({"owlv2_path": str(missing), "sam2_path": str(sam2)})
    assert str(missing) in info.value.message and "owlv2_path" in info.value.message
    assert "google/owlv2-base-patch16-ensemble" in info.value.hint and f"--local-dir {missing}" in info.value.hint
    missing = tmp_path / "sam2.1-hiera-tiny"
    with pytest.raises(MissingFileError) as info:
        OWLV2_SAM2.create({"owlv2_path": str(owlv2), "sam2_path": str(missing)})
    assert str(missing) in info.value.message and "facebook/sam2.1-hiera-tiny" in info.value.hint
    assert "hf download" in info.value.hint and info.value.exit_code == 2

    broken = tmp_path / "owlv2"
    shutil.copytree(owlv2, broken)
    (broken / "tokenizer.json").unlink()
    with pytest.raises(MissingFileError, match="incomplete: missing tokenizer"):
        OWLV2_SAM2.create({"owlv2_path": str(broken), "sam2_path": str(sam2)})
    with pytest.raises(MissingFileError, match="'sam2' model, not owlv2"):
        OWLV2_SAM2.create({"owlv2_path": str(sam2), "sam2_path": str(sam2)})
    config = json.loads((sam2 / "config.json").read_text())
    foreign = tmp_path / "sam1"
    shutil.copytree(sam2, foreign)
    (foreign / "config.json").write_text(json.dumps({**config, "model_type": "sam"}))
    with pytest.raises(MissingFileError, match="'sam' model, not sam2 or sam2_video"):
        OWLV2_SAM2.create({"owlv2_path": str(owlv2), "sam2_path": str(foreign)})
    (foreign / "config.json").write_text(json.dumps(config))
    (foreign / "model.safetensors").write_bytes(b"not weights")
    with pytest.raises(PluginLoadError, match="the SAM 2 model in .* does not load") as info:
        OWLV2_SAM2.create({"owlv2_path": str(owlv2), "sam2_path": str(foreign)})
    assert "facebook/sam2.1-hiera-tiny" in info.value.hint


def test_cuda_without_cuda_is_a_config_error(folders):
    torch = pytest.importorskip("torch", reason=EXTRA)
    if torch.cuda.is_available():
        pytest.skip("CUDA is available here")
    with pytest.raises(ConfigError, match="CUDA is not available"):
        _build(folders, device="cuda")


def test_listed_as_not_installed_without_the_extra():
    listed = caster_without({"torch", "transformers"}, "plugins", "list", "--json", "--kind", "segmenter", cwd=REPO)
    assert listed.returncode == 0, listed.stderr
    entry = {e["name"]: e for e in json.loads(listed.stdout)}["owlv2_sam2"]
    assert entry["status"] == "not installed" and {"torch", "transformers"} <= set(entry["missing"])
    assert entry["install"] == "pip install -e 'plugins/caster-owlv2-sam2[models]'"
