"""A restricted unpickler for DECO-50's `data.pkl` tables.

`pickle.load` on a downloaded file runs whatever the file names. This unpickler resolves only the
globals that a pandas DataFrame (or a dict of lists) of numbers needs under pandas 2.x / 3.x and numpy
1.x / 2.x, and refuses anything else before it is called, so a malicious `data.pkl` cannot run code.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

from deco.data.errors import DatasetError

# (module, name) pairs a numeric table needs, found by tracing the globals that real pickles resolve:
# DataFrames with object columns of lists / arrays / numpy scalars, int and float columns, RangeIndex or
# named Index, and dicts of lists or arrays; pandas 2.2 and 3.1, numpy 2, protocols 2, 4 and 5.
# Both spellings are admitted where pandas or numpy moved a name between versions.
_ALLOWED: frozenset[tuple[str, str]] = frozenset(
    [
        *((m, "_reconstruct") for m in ("numpy.core.multiarray", "numpy._core.multiarray")),
        *((m, "scalar") for m in ("numpy.core.multiarray", "numpy._core.multiarray")),
        *((m, "_frombuffer") for m in ("numpy.core.numeric", "numpy._core.numeric")),
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        *(("pandas", n) for n in ("DataFrame", "Index", "RangeIndex", "StringDtype")),
        ("pandas.core.frame", "DataFrame"),
        ("pandas.core.indexes.base", "Index"),
        ("pandas.core.indexes.base", "_new_Index"),
        ("pandas.core.indexes.range", "RangeIndex"),
        ("pandas.core.internals.managers", "BlockManager"),
        ("pandas._libs.internals", "_unpickle_block"),
        # pandas 3 keeps column labels as strings, backed by pyarrow when it is installed
        ("pandas.arrays", "ArrowStringArray"),
        ("pandas.arrays", "StringArray"),
        ("pandas.core.arrays.string_", "StringDtype"),
        ("pandas.core.arrays.string_", "StringArray"),
        ("pandas.core.arrays.string_arrow", "ArrowStringArray"),
        ("pyarrow.lib", "_restore_array"),
        ("pyarrow.lib", "py_buffer"),
        ("pyarrow.lib", "type_for_alias"),
        # pandas rebuilds block placements from slices; protocol 2 encodes bytes through _codecs
        ("builtins", "slice"),
        ("builtins", "bytearray"),
        ("_codecs", "encode"),
        # Columns that pandas itself reads back from a table's metadata: categorical, datetime (with a
        # time zone), timedelta, nullable Int64 / Float64 / boolean, string[python], a datetime index.
        # Cython's __pyx_unpickle_NDArrayBacked builds an instance of a class that is itself resolved
        # here, so it admits nothing beyond this list.
        ("pandas._libs.arrays", "__pyx_unpickle_NDArrayBacked"),
        *(
            ("pandas", n)
            for n in (
                "NA",
                "Categorical",
                "CategoricalDtype",
                "DatetimeIndex",
                "DatetimeTZDtype",
                "Int64Dtype",
                "Float64Dtype",
                "BooleanDtype",
            )
        ),
        *(
            ("pandas.arrays", n)
            for n in ("BooleanArray", "DatetimeArray", "FloatingArray", "IntegerArray", "TimedeltaArray")
        ),
        ("pandas.core.indexes.datetimes", "_new_DatetimeIndex"),
        ("pandas._libs.tslibs.offsets", "Day"),
        ("datetime", "timedelta"),
        ("datetime", "timezone"),
    ]
)


def _restore_arrow_array(*args: Any) -> Any:
    """pyarrow's own array restore, then a full validation: arrow trusts the offsets it is given, and a
    crafted string array whose offsets point past its buffer would crash the process when read."""
    import pyarrow.lib

    array = pyarrow.lib._restore_array(*args)
    array.validate(full=True)
    return array


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: Any, path: str | Path) -> None:
        super().__init__(file)
        self._path = path

    def find_class(self, module: str, name: str) -> Any:
        if module == "__builtin__":  # Python 2 spelling, written by protocol 2
            module = "builtins"
        if (module, name) not in _ALLOWED:
            raise DatasetError(
                f"refused to unpickle global {module}.{name}: a data table holds only numpy/pandas "
                "numbers, and anything else could run code",
                path=self._path,
            )
        if (module, name) == ("pyarrow.lib", "_restore_array"):
            return _restore_arrow_array
        return super().find_class(module, name)


def safe_load_pickle(path: str | Path) -> Any:
    """Unpickle `path` admitting only the numpy/pandas classes a numeric table needs."""
    path = Path(path)
    with open(path, "rb") as f:
        return _load(f, path)


def safe_loads_pickle(data: bytes, where: str | Path) -> Any:
    """`safe_load_pickle` of bytes (a member of an archive); `where` names them in errors."""
    return _load(io.BytesIO(data), where)


def _load(f: Any, where: str | Path) -> Any:
    try:
        return _RestrictedUnpickler(f, where).load()
    except DatasetError:
        raise
    except Exception as e:  # truncated or garbled file, an invalid arrow array, or pandas version skew
        raise DatasetError(f"cannot unpickle: {type(e).__name__}: {e}", path=where) from e
