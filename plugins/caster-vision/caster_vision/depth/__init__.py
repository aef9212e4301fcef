"""Depth estimators: ``video_depth`` (:mod:`caster_vision.depth.video_depth`)."""
