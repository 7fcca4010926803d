"""Finished one-off studies: each module names the docs page that tells its story; run as
``python -m experiments.studies.NAME``."""
