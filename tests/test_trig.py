import jax.numpy as jnp
import numpy as np

from aerojax import trig


def test_float32_sin_cos_match_float64_references():
    x = np.linspace(-100.0, 100.0, 400_001).astype(np.float32)
    x64 = x.astype(np.float64)
    assert np.max(np.abs(np.asarray(trig.sin(jnp.asarray(x)), np.float64) - np.sin(x64))) < 3e-7
    assert np.max(np.abs(np.asarray(trig.cos(jnp.asarray(x)), np.float64) - np.cos(x64))) < 6e-7


def test_float64_uses_the_library(x64):
    x = jnp.linspace(-10.0, 10.0, 1001)
    assert x.dtype == jnp.float64
    np.testing.assert_array_equal(trig.sin(x), jnp.sin(x))
    np.testing.assert_array_equal(trig.cos(x), jnp.cos(x))
