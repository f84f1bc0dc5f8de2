"""Hypothesis profiles for the property tests (test_properties.py, test_hostile_properties.py):

* ``ci`` (the default): a few hundred examples per property, derandomized so CI is stable;
* ``deep``: 10,000 examples per property, random, for a run by hand (minutes to hours):

      HYPOTHESIS_PROFILE=deep python -m pytest -q tests/test_hostile_properties.py
      python -m pytest -q --hypothesis-profile=deep tests/test_hostile_properties.py
"""

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from fixturekit import FixtureDrop

_COMMON = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}
settings.register_profile("ci", max_examples=200, derandomize=True, **_COMMON)
settings.register_profile("deep", max_examples=10_000, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def fixture_drop():
    """fixtures/ (tests/fixturekit.py), each clip unpacked the first time a test asks for it;
    about 0.8 MB a frame unpacked, so the folder goes at the end of the session."""
    with tempfile.TemporaryDirectory(prefix="annulus-fixtures-") as d:
        yield FixtureDrop(Path(d))
