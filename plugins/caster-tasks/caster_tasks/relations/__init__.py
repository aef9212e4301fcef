"""RelationProposers: which relations between a task's objects matter (``llm``)."""
