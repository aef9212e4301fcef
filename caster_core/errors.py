"""Errors that carry a one-line hint.

Every error a user can cause derives from :class:`CasterError`. The CLI prints
``error: <message>`` and ``hint: <hint>`` and exits with :attr:`CasterError.exit_code`
(2 for bad input, 1 for a runtime failure); a traceback is shown only with ``CASTER_DEBUG=1``.
"""

from __future__ import annotations


class CasterError(Exception):
    """Base of every caster error: a message and a one-line hint."""

    exit_code: int = 1
    default_hint: str = "rerun with CASTER_DEBUG=1 to see the traceback"

    def __init__(self, message: str, hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint or self.default_hint

    def __str__(self) -> str:
        return self.message


class BadInputError(CasterError):
    """The user's input (spec, config, file, argument) is wrong: exit code 2."""

    exit_code = 2
    default_hint = "check the input named above"


class SpecError(BadInputError):
    """A pipeline, task or scene spec does not validate."""

    default_hint = "run `caster pipeline schema` to see the accepted fields"


class ConfigError(BadInputError):
    """A plugin config does not validate."""

    default_hint = "run `caster plugins show NAME` to see the plugin's fields"


class MissingFileError(BadInputError):
    """A file the input names does not exist or cannot be read."""

    default_hint = "check the path (paths inside a spec are relative to the spec's folder)"


class UnknownPluginError(BadInputError):
    """No installed plugin of that kind has that name."""

    default_hint = "run `caster plugins list` to see what is installed"


class PluginLoadError(CasterError):
    """A plugin is installed but its module fails to import or its factory fails."""

    default_hint = "reinstall the plugin's distribution or run `caster plugins list` for details"


class StageError(CasterError):
    """A pipeline stage failed at run time; names the stage and the plugin."""

    def __init__(self, stage: str, plugin: str, cause: BaseException) -> None:
        detail = cause.message if isinstance(cause, CasterError) else f"{type(cause).__name__}: {cause}"
        hint = cause.hint if isinstance(cause, CasterError) else (
            "finished stages are kept: fix the cause and rerun with --resume"
        )
        super().__init__(f"stage '{stage}' (plugin '{plugin}') failed: {detail}", hint)
        self.stage = stage
        self.plugin = plugin
        self.cause = cause
        if isinstance(cause, CasterError):
            self.exit_code = cause.exit_code


class ContractError(CasterError):
    """A plugin fails one of its contract checks."""

    default_hint = "run `caster plugins check NAME` for the failing check's details"
