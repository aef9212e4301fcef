"""caster VideoGenerators over diffusers image-to-video pipelines (HunyuanVideo-1.5, Wan 2.2, LTX-2, LTX-Video, CogVideoX)."""
