"""caster's Executor ``ray``."""
