"""Layout of the analysis topics' Float64MultiArray blocks (docs/INTERFACES.md).

``isp/truth`` and ``isp/controller/signals`` carry ``n`` consecutive samples per
message: ``layout.dim = [sample (n), quantity (Q), axis (A)]`` with
``dim[1].label = "quantity:<name>|<name>|..."``, ``layout.data_offset = n``,
``data[0:n]`` the sample times [s], then the row-major ``(sample, quantity, axis)``
values. The single-sample layout of older bags (two dims, quantity and axis,
``data_offset = 1``, ``data[0]`` the time) is read too. One reader here serves the
nodes (``isp_ros_common``), the bag report and the tests.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["SAMPLE_LABEL", "Dim", "multiarray_samples"]

FloatArray = NDArray[np.float64]

#: Label of the sample dimension.
SAMPLE_LABEL = "sample"

#: One MultiArrayDimension: (label, size, stride).
Dim = tuple[str, int, int]


def multiarray_samples(
    dims: Sequence[Dim], data_offset: int, data: FloatArray
) -> list[tuple[float, dict[str, FloatArray]]]:
    """The samples of one message.

    Parameters
    ----------
    dims : sequence of (str, int, int)
        ``layout.dim`` as (label, size, stride).
    data_offset : int
        ``layout.data_offset``.
    data : ndarray, shape (M,)
        ``data``.

    Returns
    -------
    list of (float, dict)
        Per sample, in order: its time [s] and ``{quantity: values (A,)}`` (views
        into ``data``).

    Raises
    ------
    ValueError
        If the dimensions are not this layout or do not fit the data.
    """
    if len(dims) == 3 and dims[0][0] == SAMPLE_LABEL:
        n = int(dims[0][1])
    elif len(dims) == 2:
        n = 1
    else:
        raise ValueError("Float64MultiArray without the (sample, quantity, axis) layout")
    qdim, adim = dims[-2], dims[-1]
    label = str(qdim[0])
    if not label.startswith("quantity:"):
        raise ValueError(f"Float64MultiArray: dimension label {label!r} is not 'quantity:...'")
    names = label.split(":", 1)[1].split("|")
    nq, na = len(names), int(adim[1])
    if int(qdim[1]) != nq or data_offset != n or data.shape[0] != n + n * nq * na:
        raise ValueError(
            f"Float64MultiArray of {data.shape[0]} values (offset {data_offset}) does not fit "
            f"{n} samples x {nq} quantities x {na} axes"
        )
    block = data[n:].reshape(n, nq, na)
    return [(float(data[j]), {name: block[j, i] for i, name in enumerate(names)}) for j in range(n)]
