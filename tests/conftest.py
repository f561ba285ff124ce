import pytest

import rimless_jax  # noqa: F401  (enables float64)
from rimless_jax.model import WheelParams


@pytest.fixture
def params():
    return WheelParams()
