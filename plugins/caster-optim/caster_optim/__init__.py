"""caster-optim: optimizers for caster (``cem``, ``mppi``, ``replay``).

Importing the package imports nothing heavy; the plugin specs are in :mod:`caster_optim.specs`.
"""
