"""caster-validators: the ``vlm`` Validator, which asks a vision-language model behind an
OpenAI-compatible chat-completions server whether a video shows the task done.

The plugin's spec is :data:`caster_validators.specs.VLM`; the validator itself is
:class:`caster_validators.vlm.VLMValidator`; :mod:`caster_validators.testing` holds a fake
endpoint for the contract checks and tests.
"""

__version__ = "0.1.0"
