"""Loads the fuzz suite's hypothesis profile (see fuzzing.py): ``HYPOTHESIS_PROFILE=long`` for the full run."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import fuzzing  # noqa: E402,F401  (registers and loads the profile)
