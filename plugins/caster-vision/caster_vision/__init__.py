"""caster-vision: the ``rigid_flow`` Tracker and the ``video_depth`` DepthEstimator."""
