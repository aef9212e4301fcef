"""Checks for Optimizers."""
