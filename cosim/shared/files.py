"""Reading tables (a run's time series, a crash-tool export, test curves): CSV or Parquet, with an error
that names the file instead of a traceback."""
from __future__ import annotations

from pathlib import Path

import pandas as pd


def read_table(path: Path | str, what: str = "input") -> pd.DataFrame:
    """A CSV (one header row, comma-separated; lines starting with '#' are comments) or Parquet table."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file {path.resolve()} not found")
    try:
        if path.suffix.lower() == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path, comment="#")
    except Exception as exc:  # pandas and pyarrow raise many types for a malformed file
        raise ValueError(f"{what} file {path.resolve()} cannot be read as a table: {exc}") from None
