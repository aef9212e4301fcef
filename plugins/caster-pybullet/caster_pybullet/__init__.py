"""caster-pybullet: the PyBullet physics twin (Simulator ``pybullet``).

Importing the package imports nothing heavy; the plugin spec is in :mod:`caster_pybullet.specs`.
"""
