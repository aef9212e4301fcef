"""Checks for VideoGenerators."""
