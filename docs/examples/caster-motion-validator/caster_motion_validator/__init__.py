"""caster Validator `motion`: scores a video by the share of its frame steps that show motion."""
