"""Segmenters that need no model: ``colour_depth``."""
