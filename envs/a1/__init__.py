"""A1 task configs."""
