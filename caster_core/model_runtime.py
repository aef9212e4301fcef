"""What the plugins that run torch models share: checking that their extra is installed, and
the device and dtype they run on. Nothing here imports torch until a function needs it.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Any

from caster_core.errors import ConfigError, PluginLoadError

__all__ = ["check_device_name", "require_modules", "resolve_device", "resolve_dtype"]

_DEVICE = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")


def check_device_name(value: str, allow_auto: bool = True) -> str:
    """A config validator's check of a torch device name: ``auto`` (when allowed), ``cpu``,
    ``cuda`` or ``cuda:N``; ValueError otherwise."""
    if not _DEVICE.match(value) or (value == "auto" and not allow_auto):
        raise ValueError(f"device {value!r} must be {'auto, ' if allow_auto else ''}cpu, cuda or cuda:N")
    return value


def require_modules(plugin: str, modules: Iterable[str], install: str) -> None:
    """Raise PluginLoadError naming the first of ``modules`` that is not importable, with the
    pip command ``install``."""
    import importlib.util

    for module in modules:
        try:
            found = importlib.util.find_spec(module)
        except ImportError:
            found = None
        if found is None:
            raise PluginLoadError(f"{plugin}: the models extra is not installed ({module} is missing)", f"install it: {install}")


def resolve_device(plugin: str, requested: str) -> str:
    """``cpu`` or ``cuda[:N]`` for the configured ``requested`` (``auto``: CUDA when torch sees
    it); a CUDA device torch cannot see is a ConfigError."""
    import torch

    if requested == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if requested.startswith("cuda"):
        if not torch.cuda.is_available():
            build = f"torch {torch.__version__}" + (" is a CPU-only build" if torch.version.cuda is None else " sees no GPU")
            raise ConfigError(
                f"{plugin}: device {requested!r} was requested but CUDA is not available ({build})",
                "install a CUDA build of torch and check nvidia-smi, or set device: cpu",
            )
        index = int(requested.partition(":")[2] or 0)
        if index >= torch.cuda.device_count():
            raise ConfigError(
                f"{plugin}: device {requested!r} was requested but only {torch.cuda.device_count()} CUDA device(s) exist",
                "use cuda:0 .. cuda:N-1",
            )
    return requested


def resolve_dtype(requested: str, device: str, on_cuda: str = "float16") -> Any:
    """The torch dtype: ``requested``, or for ``auto`` ``on_cuda`` on a CUDA device and float32
    on the CPU."""
    import torch

    return getattr(torch, requested if requested != "auto" else (on_cuda if device.startswith("cuda") else "float32"))
