"""The run directory: atomic writes, content hashes, and the records that make ``--resume``
redo nothing that finished.

Every artifact is written to a temporary file in its folder and renamed into place, so a crash
leaves either the old file or the new one, never half of one. An item's *record*
(``<stage>/<item>.record.json``) is written last: it holds the item's cache key (a content hash
of everything the item was computed from) and the hashes of its files. An item whose record
matches the key and whose files match their hashes is read back instead of computed.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

TEMP_PREFIX = ".tmp-"
"""Temporary files start with this; those a crash left behind are removed on ``--resume``."""

ANSWERS = "answers"
"""The run directory's folder of model answers (:func:`caster_core.chat.answers_in`)."""


def json_dumps(data: Any) -> str:
    """Canonical JSON (sorted keys) for hashing and for files people read."""
    return json.dumps(data, sort_keys=True, indent=2, default=_json_default) + "\n"


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return dict(value)
    if isinstance(value, (set, frozenset, tuple)):
        return list(value)
    raise TypeError(f"not JSON-serializable: {type(value).__name__}")


def content_hash(*parts: Any) -> str:
    """SHA-256 of the canonical JSON of ``parts``."""
    return hashlib.sha256(json_dumps(list(parts)).encode()).hexdigest()


def file_hash(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path next to ``path`` (same suffix, so writers pick the format) that is
    renamed to ``path`` when the block succeeds and removed when it fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        tmp_path.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json(path: Path, data: Any) -> None:
    write_text(path, json_dumps(data))


def write_npz(path: Path, **arrays: Any) -> None:
    with atomic_path(path) as tmp:
        with tmp.open("wb") as handle:
            np.savez_compressed(handle, **arrays)


def read_json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


class ItemRecords:
    """Cache records of one stage's items in ``folder``."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder

    def record_path(self, item: str) -> Path:
        return self.folder / f"{item}.record.json"

    def is_done(self, item: str, key: str) -> bool:
        """True when ``item`` was finished from the same inputs and its files are intact."""
        path = self.record_path(item)
        if not path.is_file():
            return False
        try:
            record = read_json(path)
            if record.get("key") != key:
                return False
            return all(
                (self.folder / name).is_file() and file_hash(self.folder / name) == digest
                for name, digest in record["files"].items()
            )
        except (OSError, ValueError, KeyError, TypeError):
            return False

    def mark_done(self, item: str, key: str, files: Sequence[Path], extra: Mapping[str, Any] | None = None) -> None:
        """Write the record of ``item`` (after its files are in place)."""
        record = {"key": key, "files": {p.name: file_hash(p) for p in files}, **(extra or {})}
        write_json(self.record_path(item), record)

    def files(self, item: str) -> list[Path]:
        """The files recorded for ``item``."""
        return [self.folder / name for name in read_json(self.record_path(item))["files"]]
