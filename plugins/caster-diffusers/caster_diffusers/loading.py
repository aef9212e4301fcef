"""Finding, checking and loading a diffusers image-to-video pipeline.

A model folder is in diffusers layout: ``model_index.json`` names the pipeline class and one
subfolder per component. Before anything heavy is loaded the folder is checked (it exists, the
index parses, every non-null component has its subfolder, every weighted component has a config
and weights), so a wrong path fails at build with a one-line error naming it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from caster_core import model_runtime
from caster_core.errors import MissingFileError
from caster_core.model_runtime import require_modules
from caster_diffusers.specs import INSTALL, DiffusersVideoConfig, ModelCard

__all__ = ["require_models_extra", "quiet_libraries", "check_model_folder", "locate_model", "resolve_device", "resolve_dtype", "load_pipeline"]

_NO_WEIGHTS = ("tokenizer", "scheduler", "feature_extractor", "image_processor", "processor", "guider")
"""Component names (prefixes) that carry no weights."""

_WEIGHT_SUFFIXES = (".safetensors", ".bin", ".pt", ".pth", ".gguf")


def _download_hint(card: ModelCard, folder: Path | str) -> str:
    return (
        f"download it on a machine that reaches the hub: `hf download {card.hub_id} --local-dir {folder}`, "
        "then set model_path (see docs/video-models.md)"
    )


def check_model_folder(folder: Path, card: ModelCard) -> dict[str, Any]:
    """Check that ``folder`` holds a complete diffusers model for ``card``; returns its model index.

    Raises :class:`MissingFileError` naming the folder and what is missing.
    """
    who = f"{card.name}: model folder {folder}"
    if not folder.exists():
        raise MissingFileError(f"{who} does not exist", _download_hint(card, folder))
    if not folder.is_dir():
        raise MissingFileError(f"{who} is not a folder", "model_path names the folder that holds model_index.json")
    index_path = folder / "model_index.json"
    if not index_path.is_file():
        raise MissingFileError(f"{who} has no model_index.json (not a diffusers model folder)", _download_hint(card, folder))
    try:
        index = json.loads(index_path.read_text())
    except (OSError, ValueError) as exc:
        raise MissingFileError(f"{who}: model_index.json does not parse ({exc})", _download_hint(card, folder)) from None
    found = index.get("_class_name")
    if found != card.pipeline_class:
        raise MissingFileError(
            f"{who} holds a {found} model, not a {card.pipeline_class} (image-to-video)",
            f"point model_path at the {card.hub_id} folder (image-to-video, diffusers layout)",
        )
    missing = []
    for component, value in sorted(index.items()):
        if component.startswith("_") or not (isinstance(value, list) and len(value) == 2 and value[0] is not None):
            continue
        sub = folder / component
        if not sub.is_dir():
            missing.append(f"{component}/")
        elif not component.startswith(_NO_WEIGHTS):
            files = [p.name for p in sub.iterdir()]
            if "config.json" not in files:
                missing.append(f"{component}/config.json")
            if not any(name.endswith(_WEIGHT_SUFFIXES) for name in files):
                missing.append(f"{component}/ weights")
    if missing:
        raise MissingFileError(f"{who} is incomplete: missing {', '.join(missing)}", _download_hint(card, folder))
    return index


def require_models_extra(name: str) -> None:
    """Raise :class:`PluginLoadError` with the pip command unless torch, diffusers and transformers import."""
    require_modules(name, ("torch", "diffusers", "transformers", "huggingface_hub"), INSTALL)


def locate_model(config: DiffusersVideoConfig) -> Path:
    """The local folder of the configured model: ``model_path``, or the hub id's snapshot in the
    local Hugging Face cache (downloaded first only with ``allow_download``). Checked."""
    card = config.card()
    if config.model_path is not None:
        folder = Path(config.model_path).expanduser()
    else:
        hub_id = config.hub_id or card.hub_id
        from huggingface_hub import snapshot_download

        try:
            folder = Path(snapshot_download(hub_id, revision=config.revision, local_files_only=not config.allow_download))
        except Exception as exc:  # noqa: BLE001 - offline, unknown id, gated repo: all end here
            where = "is not in the local Hugging Face cache" if not config.allow_download else "could not be downloaded"
            raise MissingFileError(
                f"{card.name}: model {hub_id} {where} ({type(exc).__name__})",
                "set model_path to a local model folder, or allow_download: true on a machine that reaches the hub",
            ) from None
    check_model_folder(folder, card)
    return folder


def resolve_device(config: DiffusersVideoConfig) -> str:
    """``cpu`` or ``cuda[:N]``; a CUDA device that torch cannot see is a :class:`ConfigError`."""
    return model_runtime.resolve_device(config.card().name, config.device)


def resolve_dtype(config: DiffusersVideoConfig, device: str) -> Any:
    """The torch dtype: the configured one, or bfloat16 on CUDA and float32 on the CPU."""
    return model_runtime.resolve_dtype(config.dtype, device, on_cuda="bfloat16")


def quiet_libraries() -> None:
    """Turn off the download/loading progress bars and info chatter of diffusers and transformers
    (caster reports progress itself); warnings and errors still show."""
    import diffusers
    import transformers

    diffusers.utils.logging.disable_progress_bar()
    diffusers.utils.logging.set_verbosity_error()
    transformers.utils.logging.disable_progress_bar()
    transformers.utils.logging.set_verbosity_error()


def load_pipeline(config: DiffusersVideoConfig, folder: Path, device: str, dtype: Any) -> Any:
    """Load the pipeline class of the config's model from ``folder`` (no network) and apply the
    device placement and memory savers."""
    import diffusers

    quiet_libraries()
    card = config.card()
    pipeline_class = getattr(diffusers, card.pipeline_class)
    try:
        pipe = pipeline_class.from_pretrained(folder, dtype=dtype, local_files_only=True)
    except Exception as exc:  # noqa: BLE001 - a corrupt or mismatched folder
        raise MissingFileError(
            f"{card.name}: model folder {folder} does not load as {card.pipeline_class}: {type(exc).__name__}: {exc}".split("\n")[0],
            _download_hint(card, folder),
        ) from exc
    if config.cpu_offload == "model":
        pipe.enable_model_cpu_offload(device=device)
    elif config.cpu_offload == "sequential":
        pipe.enable_sequential_cpu_offload(device=device)
    else:
        pipe.to(device)
    vae = getattr(pipe, "vae", None)
    if config.vae_tiling and vae is not None and hasattr(vae, "enable_tiling"):
        vae.enable_tiling()
    if config.vae_slicing and vae is not None and hasattr(vae, "enable_slicing"):
        vae.enable_slicing()
    pipe.set_progress_bar_config(disable=True)
    return pipe
