"""caster-video-io: the ``files`` VideoGenerator, which reads videos a user already has.

The plugin's spec (config model, entry point target) is :data:`caster_video_io.specs.FILES`;
the generator itself is :class:`caster_video_io.files.FilesVideoGenerator`.
"""

__version__ = "0.1.0"
