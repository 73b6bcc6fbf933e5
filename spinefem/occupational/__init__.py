"""Occupational loading: tasks, the link-segment load model, the FE model of a task."""
