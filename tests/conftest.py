import math

import pytest

import rimless_jax  # noqa: F401  (enables float64)
from rimless_jax.model import WheelParams

PHI_PAPER = math.radians(18.26)


@pytest.fixture
def params():
    return WheelParams()
