"""Suite-wide settings."""

from __future__ import annotations

import os

from hypothesis import settings

# CI explores a fixed, seeded set of examples so a landing never depends on a lucky draw; locally
# hypothesis keeps searching new examples (and replays any failure it found from .hypothesis/).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
