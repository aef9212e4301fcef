"""The diffusers generators on tiny random pipelines: the real loading path from a saved folder,
standardization, provenance, one load per run, and the errors a user meets."""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest

pytest.importorskip("diffusers", reason="needs caster-diffusers[models]: the full set-up (requirements/full.txt)")
torch = pytest.importorskip("torch", reason="needs caster-diffusers[models]: the full set-up (requirements/full.txt)")

from caster_core.errors import ConfigError, MissingFileError  # noqa: E402
from caster_core.registry import Registry  # noqa: E402
from caster_core.standardize import center_crop_box, standardize_video  # noqa: E402
from caster_core.testing.fixtures import tiny_observation, tiny_task  # noqa: E402
from caster_diffusers import generator as generator_module  # noqa: E402
from caster_diffusers.generator import generation_size  # noqa: E402
from caster_diffusers.specs import MODELS  # noqa: E402
from caster_diffusers.tiny import TINY_SETTINGS, copy_tiny_pipeline  # noqa: E402

NAMES = ("hunyuanvideo15", "wan22", "ltx2", "ltx", "cogvideox")


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.discover()


def _build(registry: Registry, name: str, folder, **overrides):
    config = {"model_path": str(folder), "device": "cpu", **TINY_SETTINGS[name], **overrides}
    return registry.create("video_generator", name, config)


@pytest.mark.parametrize("name", NAMES)
def test_generates_standardized_video_from_saved_folder(registry, name, tmp_path):
    folder = copy_tiny_pipeline(name, tmp_path / name)
    generator = _build(registry, name, folder)
    observation = tiny_observation(width=80, height=44)  # an aspect no model generates exactly
    video = generator.generate(tiny_task(), observation, 3, 7, 10.0)
    assert video.frames.shape == (7, 44, 80, 3) and video.frames.dtype == np.uint8
    assert video.fps == 10.0 and video.depth is None
    assert video.frames.std() > 0  # a real decode, not a blank
    provenance = json.loads(json.dumps(dict(video.provenance), allow_nan=False))
    assert provenance["generator"] == name and provenance["seed"] == 3
    assert provenance["prompt"] == tiny_task().prompt
    assert provenance["model"]["pipeline"] == MODELS[name].pipeline_class
    assert provenance["model"]["folder"] == str(folder)
    assert provenance["settings"]["model_frames"] == TINY_SETTINGS[name]["model_frames"]
    assert provenance["source_num_frames"] >= TINY_SETTINGS[name]["model_frames"] - 1
    assert provenance["size"] == [80, 44] and provenance["num_frames"] == 7
    source_size = tuple(provenance["source_size"])
    assert provenance["crop"] == list(center_crop_box(source_size, (80, 44)))
    assert set(provenance["timings_s"]) == {"load", "generate"}


def test_output_is_the_standardized_pipeline_output(registry, tmp_path):
    """The generator's frames are exactly standardize_video of what the pipeline returns for the
    seed, with the conditioning image centre-cropped and resized to the generation size."""
    folder = copy_tiny_pipeline("wan22", tmp_path / "wan22")
    generator = _build(registry, "wan22", folder, record_timings=False, time_mode="real_time")
    observation = tiny_observation(width=64, height=48)
    video = generator.generate(tiny_task(), observation, 5, 6, 8.0)

    pipe = generator.pipeline
    gen_size = generation_size((64, 48), TINY_SETTINGS["wan22"]["target_area_px"], 16)
    assert gen_size == (32, 16)
    from PIL import Image

    image, _ = standardize_video(np.asarray(observation.rgb)[None], 1.0, 1, 1.0, size=gen_size)
    raw = pipe(
        image=Image.fromarray(image[0]), prompt=tiny_task().prompt, negative_prompt=None, num_frames=5,
        num_inference_steps=2, output_type="np", width=32, height=16, guidance_scale=3.5, guidance_scale_2=3.5,
        generator=torch.Generator().manual_seed(5), max_sequence_length=16,
    ).frames[0]
    raw_uint8 = np.clip(np.rint(raw.astype(np.float64) * 255), 0, 255).astype(np.uint8)
    expected, _ = standardize_video(raw_uint8, 16.0, 6, 8.0, size=(64, 48), time_mode="real_time")
    np.testing.assert_array_equal(video.frames, expected)
    assert video.provenance["source_size"] == [32, 16] and video.provenance["crop"] == [5, 0, 21, 16]
    assert video.provenance["settings"]["boundary_ratio"] == 0.9  # the two experts, as the folder says


def test_pipeline_is_loaded_once_and_reused_across_seeds(registry, tmp_path, monkeypatch):
    calls = []
    real = generator_module.load_pipeline

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(generator_module, "load_pipeline", counting)
    folder = copy_tiny_pipeline("cogvideox", tmp_path / "cogvideox")
    generator = _build(registry, "cogvideox", folder)
    assert calls == []  # building checks the folder but loads nothing
    first = generator.generate(tiny_task(), tiny_observation(), 0, 4, 24.0)
    pipe = generator.pipeline
    second = generator.generate(tiny_task(), tiny_observation(), 1, 4, 24.0)
    assert len(calls) == 1 and generator.pipeline is pipe
    assert first.provenance["timings_s"]["load"] == second.provenance["timings_s"]["load"]
    assert not np.array_equal(first.frames, second.frames)  # seeds differ


def test_model_defaults_fill_the_settings(registry, tmp_path):
    folder = copy_tiny_pipeline("ltx2", tmp_path / "ltx2")
    generator = _build(registry, "ltx2", folder, record_timings=False)
    video = generator.generate(tiny_task(), tiny_observation(), 0, 3, 24.0)
    settings = video.provenance["settings"]
    assert settings["num_inference_steps"] == 8 and settings["distilled"] is True  # the distilled sigmas
    assert settings["guidance_scale"] == 1.0 and settings["model_fps"] == 24.0
    assert settings["dtype"] == "float32" and settings["device"] == "cpu"


def test_hunyuan_guidance_goes_to_its_guider(registry, tmp_path):
    folder = copy_tiny_pipeline("hunyuanvideo15", tmp_path / "hy")
    generator = _build(registry, "hunyuanvideo15", folder, guidance_scale=2.5)
    generator.generate(tiny_task(), tiny_observation(), 0, 3, 24.0)
    assert generator.pipeline.guider.guidance_scale == 2.5


def test_missing_model_folder_names_it(registry, tmp_path):
    missing = tmp_path / "models" / "Wan2.2-I2V-A14B-Diffusers"
    with pytest.raises(MissingFileError) as info:
        registry.create("video_generator", "wan22", {"model_path": str(missing), "device": "cpu"})
    assert str(missing) in info.value.message and "does not exist" in info.value.message
    assert "Wan-AI/Wan2.2-I2V-A14B-Diffusers" in info.value.hint
    assert info.value.exit_code == 2


def test_incomplete_and_wrong_folders_are_named(registry, tmp_path):
    folder = copy_tiny_pipeline("wan22", tmp_path / "wan")
    (folder / "model_index.json").rename(tmp_path / "index.json")
    with pytest.raises(MissingFileError, match="no model_index.json"):
        registry.create("video_generator", "wan22", {"model_path": str(folder), "device": "cpu"})
    (tmp_path / "index.json").rename(folder / "model_index.json")
    for weights in (folder / "transformer_2").glob("*.safetensors"):
        weights.unlink()
    shutil.rmtree(folder / "vae")
    with pytest.raises(MissingFileError) as info:
        registry.create("video_generator", "wan22", {"model_path": str(folder), "device": "cpu"})
    assert "incomplete" in info.value.message and "transformer_2/ weights" in info.value.message and "vae/" in info.value.message
    cog = copy_tiny_pipeline("cogvideox", tmp_path / "cog")
    with pytest.raises(MissingFileError, match="CogVideoXImageToVideoPipeline model, not a WanImageToVideoPipeline"):
        registry.create("video_generator", "wan22", {"model_path": str(cog), "device": "cpu"})


def test_hub_id_not_in_cache_is_a_clear_error(registry, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "empty-cache"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(MissingFileError) as info:
        registry.create("video_generator", "cogvideox", {"device": "cpu"})
    assert "zai-org/CogVideoX1.5-5B-I2V is not in the local Hugging Face cache" in info.value.message
    assert "model_path" in info.value.hint


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_requested_but_absent(registry, tmp_path):
    folder = copy_tiny_pipeline("wan22", tmp_path / "wan")
    with pytest.raises(ConfigError) as info:
        _build(registry, "wan22", folder, device="cuda")
    assert "CUDA is not available" in info.value.message and "device: cpu" in info.value.hint


def test_out_of_memory_names_the_memory_savers(registry, tmp_path):
    folder = copy_tiny_pipeline("wan22", tmp_path / "wan")
    generator = _build(registry, "wan22", folder)

    class Exhausted:
        """The loaded pipeline, raising what torch raises on a GPU that is too small."""

        def __init__(self, pipe):
            self.pipe = pipe

        def __getattr__(self, name):
            return getattr(self.pipe, name)

        def __call__(self, **kwargs):
            raise torch.OutOfMemoryError("CUDA out of memory. Tried to allocate 20.00 GiB")

    generator._pipe = Exhausted(generator.pipeline)
    with pytest.raises(ConfigError) as info:
        generator.generate(tiny_task(), tiny_observation(), 0, 4, 24.0)
    assert "out of GPU memory" in info.value.message
    for saver in ("cpu_offload", "vae_tiling", "vae_slicing"):
        assert saver in info.value.hint


def test_config_rules(registry):
    spec = registry.get("video_generator", "wan22")
    with pytest.raises(ConfigError, match="4k\\+1"):
        spec.validate_config({"model_frames": 80})
    with pytest.raises(ConfigError, match="device"):
        spec.validate_config({"device": "gpu"})
    with pytest.raises(ConfigError, match="8 steps"):
        registry.get("video_generator", "ltx2").validate_config({"num_inference_steps": 20})
    with pytest.raises(ConfigError, match="own frame size"):
        registry.get("video_generator", "hunyuanvideo15").validate_config({"target_area_px": 4096})


def test_generation_size_keeps_aspect_on_the_multiple():
    width, height = generation_size((640, 480), 480 * 832, 16)
    assert width % 16 == 0 and height % 16 == 0
    assert abs(width / height - 4 / 3) < 0.05 and width * height <= 480 * 832
    assert generation_size((48, 64), 32 * 32, 16) == (16, 32)


def test_pipeline_run_with_missing_folder_exits_2_naming_it(registry, tmp_path):
    import subprocess

    if "mujoco" not in registry.names("simulator") or "paper" not in registry.names("task_suite"):
        pytest.skip("the mujoco twin or the paper task suite is not installed")

    missing = tmp_path / "no-such-model"
    spec = tmp_path / "wan.yaml"
    spec.write_text(
        "format: 1\nname: wan_missing\nseed: 0\ntask: banana_in_pan\nnum_videos: 1\n"
        f"stages:\n  simulator: {{plugin: mujoco}}\n  video_generator: {{plugin: wan22, model_path: {missing}, device: cpu}}\n"
    )
    code = "from caster_core.cli.main import entry_point; entry_point()"
    validated = subprocess.run([sys.executable, "-c", code, "pipeline", "validate", str(spec)], capture_output=True, text=True, timeout=120)
    assert validated.returncode == 0, validated.stdout + validated.stderr  # the folder is checked at build, not here
    ran = subprocess.run(
        [sys.executable, "-c", code, "pipeline", "run", str(spec), "--out", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=300,
    )
    output = ran.stdout + ran.stderr
    assert ran.returncode == 2, output
    assert str(missing) in output and "does not exist" in output and "Traceback" not in output
