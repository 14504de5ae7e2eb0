"""Bad input is refused with a ValueError that says what is wrong."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from flexarm_runtime import ArmParams, load_model


@pytest.mark.parametrize("n", [0, -1, 2.5, True, "2"])
def test_load_model_rejects_bad_n(n):
    with pytest.raises(ValueError, match="n must be"):
        load_model(n)


@pytest.mark.parametrize("given", [5, 7, 0])
def test_wrong_length_z_names_expected_and_given(model2, nominal, given):
    with pytest.raises(ValueError) as info:
        model2.mass_matrix(np.zeros(given), nominal)
    msg = str(info.value)
    assert re.search(r"\b6\b", msg), msg          # expected length k = 6
    assert re.search(rf"\b{given}\b", msg), msg   # given length


def test_wrong_length_zd_and_u(model2, nominal):
    z = np.zeros(6)
    with pytest.raises(ValueError, match=r"zd.*\b6\b.*\b4\b"):
        model2.h(z, np.zeros(4), nominal)
    with pytest.raises(ValueError, match=r"u.*\b2\b.*\b3\b"):
        model2.forward_dynamics(z, z, np.zeros(3), nominal)


def test_two_dimensional_or_nonfinite_state(model2, nominal):
    with pytest.raises(ValueError):
        model2.grad_V(np.zeros((6, 1)), nominal)
    z = np.zeros(6)
    z[3] = math.nan
    with pytest.raises(ValueError):
        model2.grad_V(z, nominal)


def test_replace_unknown_name():
    with pytest.raises(ValueError, match="'bogus'"):
        ArmParams.nominal().replace(bogus=1)


def test_replace_returns_new_immutable_object():
    p = ArmParams.nominal()
    q = p.replace(m_p=4.5, J_p=1.125)
    assert (q.m_p, q.J_p, p.m_p, p.J_p) == (4.5, 1.125, 4.0, 1.0)
    with pytest.raises(AttributeError):
        p.m_p = 3.0  # type: ignore[misc]


@pytest.mark.parametrize("field, value", [
    ("m_p", -1.0), ("m_h", -0.1), ("J_p", -1e-9), ("J1", -1.0), ("g", -9.81),
    ("rho1", -1.35), ("rho2", 0.0), ("EI1", 0.0), ("EI2", -530.0),
    ("L1", 0.0), ("L1", -1.6), ("L2", -0.8),
    ("m_p", math.nan), ("L2", math.nan), ("EI1", math.inf), ("g", -math.inf),
    ("m_p", "heavy"),
])
def test_nonphysical_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        ArmParams.nominal().replace(**{field: value})


def test_zero_masses_are_allowed():
    p = ArmParams.nominal().replace(m_h=0.0, m_p=0.0, J_h=0.0, J_p=0.0, J1=0.0, g=0.0)
    assert p.as_vector()[6:].tolist() == [0.0] * 6


def test_as_vector_order():
    p = ArmParams.nominal()
    np.testing.assert_array_equal(
        p.as_vector(), [1.6, 0.8, 1.35, 1.2, 5200.0, 530.0, 4.6, 0.46, 0.0, 4.0, 1.0, 9.81])
