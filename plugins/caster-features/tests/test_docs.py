"""The plugin page documents every config field of the three plugins, with its default."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from caster_features.specs import CASTER, MIMIC, TASK

PAGE = Path(__file__).resolve().parents[3] / "docs" / "feature-extractors" / "caster.md"
ROW = re.compile(r"^\| `(\w+)` \| `([^`]*)` \|", re.M)


@pytest.mark.parametrize("spec", [CASTER, MIMIC, TASK], ids=lambda s: s.name)
def test_page_lists_every_field_with_its_default(spec) -> None:
    text = PAGE.read_text()
    section = text.split(f"## `{spec.name}`", 1)[1].split("\n## ", 1)[0]
    documented = dict(ROW.findall(section))
    defaults = spec.config().model_dump(mode="json")
    assert sorted(documented) == sorted(defaults), f"{spec.name}: fields on the page {sorted(documented)}"
    for name, value in defaults.items():
        shown = documented[name]
        expected = value if isinstance(value, str) else json.dumps(value).replace('"', "")
        assert shown.replace(" ", "") == str(expected).replace(" ", ""), f"{spec.name}.{name}: page says {shown!r}, default is {value!r}"
