"""The integrators' Butcher tableaus are scipy's, number for number (fsms.jit._tableaus)."""

import numpy as np
import pytest

from fsms.jit import integrate
from fsms.jit._tableaus import TABLEAUS, _scipy_tables

SCIPY = _scipy_tables()


@pytest.mark.parametrize("name", sorted(SCIPY))
def test_tableau_equals_scipys(name):
    ours = getattr(integrate, name)
    theirs = np.asarray(SCIPY[name], dtype=np.float64)
    assert ours.shape == theirs.shape and ours.flags.c_contiguous
    np.testing.assert_array_equal(ours, theirs)  # bit for bit


def test_every_tableau_is_checked():
    assert set(TABLEAUS) == set(SCIPY)
