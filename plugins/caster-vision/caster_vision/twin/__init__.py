"""Twin builders: scenes built from what the robot sees (``primitives``)."""
