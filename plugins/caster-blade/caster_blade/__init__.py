"""The BLADE baseline: symbolic skeletons from a domain's PDDL operators, skills taken greedily."""
