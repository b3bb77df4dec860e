"""Test configuration: two CPU devices (as on the target machine) and an opt-in float64 fixture.

float64 is switched on only inside tests that ask for the `x64` fixture (numerical-order tests);
the library itself never changes jax.config.
"""

import jax
import pytest

jax.config.update("jax_num_cpu_devices", 2)


@pytest.fixture
def x64():
    """Run the test body with float64 enabled."""
    with jax.enable_x64(True):
        yield
