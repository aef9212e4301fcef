"""caster-dp3: the ``dp3_diffusion`` skill sampler and effect model (point-cloud-conditioned
diffusion, one model per skill). ``caster_dp3.specs`` and ``caster_dp3.config`` are light; the
rest needs the ``[models]`` extra (torch)."""
