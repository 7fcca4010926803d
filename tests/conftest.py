"""Test configuration: under CI (CI=true), hypothesis draws the same examples on every run, so that a
red build can be reproduced; locally it explores new examples each time."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI", "").lower() == "true":
    settings.load_profile("ci")
