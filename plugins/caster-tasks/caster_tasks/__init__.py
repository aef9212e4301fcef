"""caster-tasks: the paper's twelve tabletop tasks as a TaskSuite (``paper``)."""
