"""caster-temporal: the TemporalSegmenters ``contact`` (gripper width and joint torque, no model)
and ``vlm`` (a video-language model over an OpenAI-compatible API)."""
