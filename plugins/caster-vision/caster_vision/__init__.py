"""caster-vision: the ``rigid_flow`` Tracker, the ``video_depth`` DepthEstimator, the ``colour_depth``
Segmenter and the ``primitives`` TwinBuilder."""
