"""Trackers: ``rigid_flow`` (:mod:`caster_vision.tracking.rigid_flow`)."""
