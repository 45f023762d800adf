"""isp_core.layout: the block layout of the truth / signal topics."""

from __future__ import annotations

import numpy as np
import pytest
from isp_core.layout import multiarray_samples

NAMES = ("los_rad", "torque_applied_nm", "at_stop")
AXES = "axis:elevation_joint|azimuth_joint"


def _block(n: int, rng: np.random.Generator) -> tuple[list[tuple[str, int, int]], np.ndarray]:
    nq = len(NAMES)
    dims = [("sample", n, n * nq * 2), ("quantity:" + "|".join(NAMES), nq, nq * 2), (AXES, 2, 2)]
    t = np.arange(n) * 1e-3 + 0.5
    return dims, np.concatenate([t, rng.standard_normal(n * nq * 2)])


def test_block_samples_in_order_with_their_rows() -> None:
    rng = np.random.default_rng(3)
    dims, data = _block(7, rng)
    got = multiarray_samples(dims, 7, data)
    assert [t for t, _ in got] == list(np.arange(7) * 1e-3 + 0.5)
    values = data[7:].reshape(7, len(NAMES), 2)
    for j, (_, rows) in enumerate(got):
        assert list(rows) == list(NAMES)
        for i, name in enumerate(NAMES):
            np.testing.assert_array_equal(rows[name], values[j, i])


def test_single_sample_layout_of_older_bags() -> None:
    dims = [("quantity:" + "|".join(NAMES), 3, 6), (AXES, 2, 2)]
    data = np.arange(7.0)
    ((t, rows),) = multiarray_samples(dims, 1, data)
    assert t == 0.0
    np.testing.assert_array_equal(rows["at_stop"], [5.0, 6.0])


@pytest.mark.parametrize(
    "change",
    ["short data", "wrong offset", "no quantity label", "four dims", "quantity count"],
)
def test_layouts_that_do_not_fit_are_refused(change: str) -> None:
    dims, data = _block(3, np.random.default_rng(4))
    offset = 3
    if change == "short data":
        data = data[:-1]
    elif change == "wrong offset":
        offset = 1
    elif change == "no quantity label":
        dims[1] = ("q:" + "|".join(NAMES), 3, 6)
    elif change == "four dims":
        dims = [*dims, ("extra", 1, 1)]
    else:
        dims[1] = (dims[1][0], 4, 8)
    with pytest.raises(ValueError):
        multiarray_samples(dims, offset, data)
