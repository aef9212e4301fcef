"""Fakes for tests only, named as fakes. Import the module of the kind you need."""
