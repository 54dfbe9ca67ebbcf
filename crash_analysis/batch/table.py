"""Result tables: rows of dicts to Parquet (pyarrow) and CSV, with one column set for all.

The columns are the union of the rows' keys in the order they first appear; a row without a
column has it empty (null in Parquet, an empty field in CSV). A column's type is what pyarrow
infers from its values (a column of numbers and nulls is float64 or int64).
"""

from collections.abc import Sequence
import csv
import pathlib
from typing import Any


def columns_of(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Return every key of the rows, in the order keys first appear."""
    return list(dict.fromkeys(key for row in rows for key in row))


def write_tables(
    rows: Sequence[dict[str, Any]], parquet_path: pathlib.Path, csv_path: pathlib.Path
) -> None:
    """Write the rows to `parquet_path` and `csv_path` (each written whole, then renamed)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = columns_of(rows)
    table = pa.table({name: [row.get(name) for row in rows] for name in columns})
    partial = parquet_path.with_name(parquet_path.name + '.partial')
    pq.write_table(table, partial)
    partial.replace(parquet_path)
    partial = csv_path.with_name(csv_path.name + '.partial')
    with open(partial, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    partial.replace(csv_path)
