"""Checks of the project itself (mutation check, the env page from its docstring, a long run's memory);
run as ``python -m experiments.checks.NAME``."""
