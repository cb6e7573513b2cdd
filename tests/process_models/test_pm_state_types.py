"""State mapping accepts any integer type a backend reports, and nothing else."""

from __future__ import annotations

import numpy as np
import pytest

from process_models.state import state_vector
from sbc.kernel.contracts import CellObservation
from sbc.kernel.errors import CellError
from sbc.kernel.product import default_product


def test_numpy_part_numbers_are_accepted():
    product = default_product()
    obs = CellObservation(tuple(np.array([1, 0, 2])), tuple(np.array([1])))
    assert state_vector(product, 3, obs) == (1, 0, 0, 0, 0, 0, 0, 0, 1, 0, 2)


@pytest.mark.parametrize("bad", [1.0, "1", True, None])
def test_other_types_are_refused(bad):
    with pytest.raises(CellError, match="TL 1"):
        state_vector(default_product(), 3, CellObservation((bad, 0, 2), ()))
