"""caster VideoGenerator ``scripted``: scripted human strategies rendered in the twin, with a
named, documented error model and a hand-like occluder (see docs/video-generators/scripted.md)."""

__version__ = "0.1.0"
