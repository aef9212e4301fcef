"""Reading YAML specs with errors a person can act on: file and line for malformed YAML, the
dotted path of the field for a validation error."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from caster_core.errors import MissingFileError, SpecError

M = TypeVar("M", bound=BaseModel)


def load_yaml(path: Path) -> Any:
    """The parsed content of a YAML file."""
    if not path.is_file():
        raise MissingFileError(f"file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissingFileError(f"cannot read {path}: {exc}") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(path)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SpecError(f"{where}: malformed YAML: {problem}", "check the indentation and quoting on that line") from exc


def format_location(loc: tuple[Any, ...]) -> str:
    """``('stages', 'optimizer', 'cem', 'population')`` -> ``stages.optimizer.cem.population``;
    list indices become ``[i]``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def validation_message(exc: ValidationError, source: str, prefix: tuple[str, ...] = ()) -> str:
    """One line for the first error of ``exc``: ``source: dotted.path: what is wrong``;
    ``prefix`` is where the validated data sits in the file."""
    first = exc.errors()[0]
    loc = prefix + tuple(first["loc"])
    message = first["msg"]
    if first["type"] == "extra_forbidden":
        message = f"unknown field '{loc[-1]}'"
    elif first["type"] == "missing":
        message = f"required field '{loc[-1]}' is missing"
    elif "input" in first and first["type"] not in ("union_tag_invalid",):
        message = f"{message} (got {first['input']!r})"[:300]
    more = len(exc.errors()) - 1
    suffix = f" (and {more} more error{'s' if more > 1 else ''})" if more > 0 else ""
    return f"{source}: {format_location(loc)}: {message}{suffix}"


def validate(model: type[M], data: Any, source: str, hint: str | None = None, prefix: tuple[str, ...] = ()) -> M:
    """``model.model_validate(data)`` raising :class:`SpecError` with the field's dotted path."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise SpecError(validation_message(exc, source, prefix), hint) from exc


def load_model(model: type[M], path: Path, hint: str | None = None) -> M:
    """Load and validate a YAML file as ``model``."""
    return validate(model, load_yaml(path), str(path), hint)
