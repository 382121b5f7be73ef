"""Columnar helpers the Rerun SDK lacks: a batch of tensors (bar charts) in one column.

``rr.BarChart.columns(values=...)`` takes one tensor ("Tensors do not support batches" in
rerun-sdk 0.41), so logging a bar chart per step costs a full ``rr.log`` each (about 30 µs,
more on a loaded machine). :func:`bar_chart_column` builds the Arrow array of ``n`` 1-D
tensors directly, in the exact type the SDK produces for one tensor (read from the SDK at
import, so a change of type fails loudly in the tests instead of writing a foreign column),
and returns a column for ``send_columns``: under 1 µs per row.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun import ComponentColumn

_CODES = {np.dtype(np.float32): "F32", np.dtype(np.float64): "F64"}


class _ArrowBatch:
    """The minimal component-batch interface ``ComponentColumn`` reads."""

    def __init__(self, array: pa.Array) -> None:
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


def _reference_type() -> pa.DataType:
    return rr.components.TensorDataBatch(np.zeros(1, np.float32)).as_arrow_array().type


_TENSOR_TYPE = _reference_type()
_BAR_DESCRIPTOR = list(rr.BarChart.columns(values=np.zeros(1, np.float32)))[0].descriptor


def tensor_array(values: np.ndarray) -> pa.Array:
    """(n, k) float32/float64 -> an Arrow array of n tensors of shape (k,)."""
    v = np.ascontiguousarray(values)
    if v.ndim != 2:
        raise ValueError(f"values must be 2-D (rows, bars), got shape {v.shape}")
    if v.dtype not in _CODES:
        v = v.astype(np.float64)
    n, k = v.shape
    dt = _TENSOR_TYPE
    shape_t = dt.field("shape").type
    shape = pa.ListArray.from_arrays(
        pa.array(np.arange(n + 1, dtype=np.int32)), pa.array(np.full(n, k, np.uint64)), type=shape_t
    )
    names = pa.nulls(n, type=dt.field("names").type)
    union_t = dt.field("buffer").type
    code = _CODES[v.dtype]
    children = []
    for f in union_t:
        if f.name == code:
            offsets = pa.array(np.arange(0, n * k + 1, k, dtype=np.int32))
            children.append(pa.ListArray.from_arrays(offsets, pa.array(v.reshape(-1)), type=f.type))
        else:
            children.append(pa.array([], type=f.type))
    type_id = union_t.type_codes[[f.name for f in union_t].index(code)]
    buffer = pa.Array.from_buffers(
        union_t,
        n,
        [None, pa.py_buffer(np.full(n, type_id, np.int8)), pa.py_buffer(np.arange(n, dtype=np.int32))],
        children=children,
    )
    return pa.StructArray.from_arrays([shape, names, buffer], fields=list(dt))


def bar_chart_column(values: np.ndarray) -> ComponentColumn:
    """A ``BarChart:values`` column of one bar chart per row of ``values`` (n, k)."""
    return ComponentColumn(_BAR_DESCRIPTOR, _ArrowBatch(tensor_array(values)))
