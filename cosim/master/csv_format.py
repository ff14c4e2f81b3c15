"""The CSV text of recorded rows: the header, String fields quoted as RFC 4180 says, every type written as what it
is (floats with a number of significant digits, Float32 with the shortest text that reads back as the same Float32,
integers and Enumerations as whole numbers, Booleans as 0 and 1, Binary as hex)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosim.core.errors import ConfigError
from cosim.core.variables import TYPES

MAX_PRECISION = 17    # significant digits that write every float64 exactly; more only adds noise digits


def check_precision(precision: object, where: str = "precision") -> int:
    """The number of significant digits of recorded floats: a whole number from 1 to MAX_PRECISION."""
    if not isinstance(precision, int) or isinstance(precision, bool) or not 1 <= precision <= MAX_PRECISION:
        raise ConfigError(f"{where} must be a whole number of significant digits from 1 to {MAX_PRECISION} "
                          f"({MAX_PRECISION} writes every float exactly), not {precision!r}")
    return precision


def csv_field(value: str) -> str:
    """A String value or a column name as one CSV field (RFC 4180): quoted, quotes doubled, when it holds a comma,
    quote or line break (or leading or trailing blanks, which readers may strip)."""
    if any(ch in value for ch in ',"\r\n') or value != value.strip():
        return '"' + value.replace('"', '""') + '"'
    return value


def csv_header(columns: Sequence[str]) -> str:
    """The CSV header line of `columns`, each field quoted as a value would be."""
    return ",".join(map(csv_field, columns)) + "\n"


def float_rows(block: np.ndarray, precision: int) -> str:
    """Rows of floats: what np.savetxt(fmt=f"%.{precision}g", delimiter=",") writes (the native kernel's C
    formatter, cosim.master.native.runner.csv_text, writes the same text faster)."""
    line = ",".join([f"%.{precision}g"] * block.shape[1]) + "\n"
    return "".join([line % tuple(row) for row in block.tolist()])


def typed_rows(block: np.ndarray, objects: list, types: Sequence[str], float_columns: Sequence[int],
               other_columns: Sequence[int], precision: int) -> str:
    """Rows of mixed types: the float columns (time first) from `block` (one row per row), the others from
    `objects` (len(other_columns) values per row), each written as its type says (`types`, one per column)."""
    columns: list[list[str] | None] = [None] * len(types)
    fmt = f"%.{precision}g"
    for q, j in enumerate(float_columns):
        values = block[:, q].tolist()
        if types[j] == "Float32" and precision >= 9:
            columns[j] = [str(np.float32(x)) for x in values]
        else:
            columns[j] = [fmt % x for x in values]
    no = len(other_columns)
    for q, j in enumerate(other_columns):
        values = objects[q::no]
        kind = TYPES[types[j]].kind
        if kind == "string":
            columns[j] = [csv_field(x) for x in values]
        elif kind == "binary":
            columns[j] = [(x or b"").hex() for x in values]     # fmpy gives None for a null pointer
        elif kind == "boolean":     # an FMI 2.0 Boolean is any C int: nonzero is true
            columns[j] = ["1" if x else "0" for x in values]
        else:
            columns[j] = [str(int(x)) for x in values]
    return "".join(",".join(row) + "\n" for row in zip(*columns))
