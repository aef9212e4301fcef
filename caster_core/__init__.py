"""caster core: interfaces, registry, pipeline runner and the contract suite."""

__version__ = "0.1.0"
