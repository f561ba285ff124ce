import os

import pytest
from hypothesis import settings

import rimless_jax  # noqa: F401  (enables float64)
from rimless_jax.model import WheelParams

# CI runs the property tests on a fixed example sequence, so a red run is reproducible;
# locally they explore new examples (HYPOTHESIS_PROFILE=ci to replay CI's).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI") or os.environ.get("HYPOTHESIS_PROFILE") == "ci":
    settings.load_profile("ci")


@pytest.fixture
def params():
    return WheelParams()
