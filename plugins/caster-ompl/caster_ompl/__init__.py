"""Transit planning with OMPL: collision-free arm moves between learned skills."""
