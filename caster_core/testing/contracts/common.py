"""Checks every plugin passes, whatever its kind."""

from __future__ import annotations

import json

from caster_core.errors import ConfigError
from caster_core.protocols import PROTOCOLS
from caster_core.testing.contracts.base import CheckContext, contract, require


@contract(None)
def config_round_trips(ctx: CheckContext) -> None:
    """The config survives a trip through JSON unchanged."""
    model = ctx.spec.config
    text = json.dumps(ctx.config.model_dump(mode="json"))
    again = model.model_validate(json.loads(text))
    require(again == ctx.config, f"config changed through JSON: {ctx.config!r} -> {again!r}")


@contract(None)
def config_rejects_unknown_fields(ctx: CheckContext) -> None:
    """An unknown config field is a ConfigError naming the field."""
    data = ctx.config.model_dump(mode="json") | {"no_such_field": 1}
    try:
        ctx.spec.validate_config(data)
    except ConfigError as exc:
        require("no_such_field" in str(exc), f"the error does not name the field: {exc}")
        return
    raise AssertionError("a config with an unknown field was accepted")


@contract(None)
def config_schema_is_documented(ctx: CheckContext) -> None:
    """The config's JSON Schema exists and describes every field."""
    schema = ctx.spec.config.model_json_schema()
    missing = [name for name, prop in schema.get("properties", {}).items() if not prop.get("description")]
    require(not missing, f"config fields without a description: {missing}")


@contract(None)
def implements_protocol(ctx: CheckContext) -> None:
    """The built object has every method of its kind's protocol."""
    protocol = PROTOCOLS[ctx.spec.kind.value]
    plugin = ctx.build()
    missing = [
        name for name in dir(protocol)
        if not name.startswith("_") and not hasattr(plugin, name)
    ]
    require(isinstance(plugin, protocol) and not missing, f"{type(plugin).__name__} lacks {protocol.__name__} members {missing}")
