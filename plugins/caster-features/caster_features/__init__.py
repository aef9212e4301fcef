"""caster-features: the FeatureExtractors ``caster`` (relations aggregated across videos with
disagreement weights) and ``mimic`` (one video's target pose), the RelationProposer ``task``,
and :func:`weighted_cost`, the cost a pipeline matches rollouts with."""

from caster_features.encoding import weighted_cost

__all__ = ["weighted_cost"]
