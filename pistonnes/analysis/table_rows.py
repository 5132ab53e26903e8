"""A designs table read a column at a time, as numpy: from a DataFrame in memory
(``FrameRows``) or from a finished sweep's Parquet dataset (``DatasetRows``: the columns
asked for in one scan through pyarrow.dataset, statuses as dictionary codes), and the
few rows an answer shows (``take``). What analysis.best reads, so that a sweep of ten million
designs is never one pandas frame of every row and column.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


class FrameRows:
    """The rows of a designs table as best_designs reads them: a column at a time, as
    numpy, and the few rows it shows (``take``)."""

    def __init__(self, frame: pd.DataFrame):
        self.frame = frame
        self.names = list(frame.columns)
        self.n = len(frame)

    def column(self, name: str) -> np.ndarray:
        """A numeric column as floats, a boolean one as bools (null: False)."""
        values = self.frame[name]
        if pd.api.types.is_bool_dtype(values.dtype) or name.endswith("_significant"):
            return values.astype("boolean").to_numpy(dtype=bool, na_value=False)
        return values.to_numpy(dtype=float)

    def ok(self) -> np.ndarray:
        """Where the design's status is ok (every row where the table has no status)."""
        if "status" not in self.names:
            return np.ones(self.n, dtype=bool)
        return self.frame["status"].astype(str).to_numpy() == "ok"

    def load(self, columns: list[str]) -> None:
        """Read these columns (those the table has) at once, where reading is a cost."""

    def take(self, index: np.ndarray, columns: list[str]) -> pd.DataFrame:
        return self.frame.iloc[index][columns].reset_index(drop=True)


class DatasetRows(FrameRows):
    """The rows of a finished sweep's ``designs/`` dataset, read a column at a time
    (pyarrow.dataset), the statuses as dictionary codes."""

    def __init__(self, designs_dir: Path):
        import pyarrow.dataset as pads

        options = pads.ParquetFileFormat(read_options=pads.ParquetReadOptions(dictionary_columns=["status"]))
        self.dataset = pads.dataset(str(designs_dir), format=options)
        self.names = self.dataset.schema.names
        self.n = self.dataset.count_rows()
        self.table = None

    def load(self, columns: list[str]) -> None:
        """One scan of the dataset for these columns, kept in memory (Arrow)."""
        self.table = self.dataset.to_table(columns=[c for c in dict.fromkeys(columns) if c in self.names])

    def _read(self, name: str):
        if self.table is not None and name in self.table.column_names:
            return self.table[name]
        return self.dataset.to_table(columns=[name])[name]

    def column(self, name: str) -> np.ndarray:
        import pyarrow as pa
        import pyarrow.compute as pc

        values = self._read(name)
        if pa.types.is_boolean(values.type):
            return pc.fill_null(values, False).to_numpy(zero_copy_only=False)
        return values.to_numpy(zero_copy_only=False).astype(float, copy=False)

    def ok(self) -> np.ndarray:
        if "status" not in self.names:
            return np.ones(self.n, dtype=bool)
        import pyarrow.compute as pc

        status = self._read("status")
        return np.concatenate([_is_ok(c, pc) for c in status.chunks] or [np.zeros(0, dtype=bool)])

    def take(self, index: np.ndarray, columns: list[str]) -> pd.DataFrame:
        import pyarrow as pa

        index = pa.array(np.asarray(index, dtype=np.int64))
        if self.table is not None and set(columns) <= set(self.table.column_names):
            return self.table.select(columns).take(index).to_pandas()
        return self.dataset.take(index, columns=columns).to_pandas()


def _is_ok(chunk, pc) -> np.ndarray:
    """Where a chunk of dictionary-coded statuses is "ok": its codes against the code of
    "ok" in the chunk's dictionary (a null status is not ok)."""
    labels = chunk.dictionary.to_pylist()
    if "ok" not in labels:
        return np.zeros(len(chunk), dtype=bool)
    codes = pc.fill_null(chunk.indices, -1).to_numpy(zero_copy_only=False)
    return codes == labels.index("ok")
