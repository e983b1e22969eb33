"""Result tables without pandas: the columns `simulate` keeps, and the Parquet files
`quadsim run` writes from them with pyarrow alone, against pandas' own construction."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from quadsim import load_scenario, simulate
from quadsim.foundation.storage import arrow_array, write_columns, write_parquet
from quadsim.schema import scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]


def _mixed_batch() -> list:
    """Three runs whose tables differ in columns: plain, with sensors, with rotors (one of
    them diverges, so the summary has NaN beyond the usual undefined metrics)."""
    os4 = load_scenario(ROOT / "scenarios" / "os4_rotors_sensors.yaml").resolved()
    common = {k: v for k, v in os4.items() if k not in ("rotors", "sensors")}
    common.update(duration=1.5, controllers=["fbl_paper", "fosmc_paper"])
    return [
        scenario_from_dict({**common, "name": "plain"}),
        scenario_from_dict({**common, "name": "sensed", "sensors": os4["sensors"]}),
        scenario_from_dict(
            {**common, "name": "rotors", "rotors": os4["rotors"], "envelope": {"velocity": 0.2}}
        ),
    ]


@pytest.fixture(scope="module")
def mixed():
    return simulate(_mixed_batch())


def test_the_batch_table_is_the_concatenation_of_its_runs(mixed):
    # Each run simulated alone gives its own rows; pandas.concat of those frames (the old
    # construction, which fills a column a run lacks with NaN) is the batch's table.
    assert mixed.summary["diverged"].tolist().count(True) >= 1
    alone = [simulate(s).timeseries for s in _mixed_batch()]
    assert {"x_meas", "w1", "rotor_saturated"} <= set(mixed.timeseries.columns)
    pd.testing.assert_frame_equal(mixed.timeseries, pd.concat(alone, ignore_index=True))


@pytest.mark.parametrize("table", ["summary", "timeseries"])
def test_written_columns_equal_what_pandas_writes(mixed, tmp_path, table):
    columns = getattr(mixed, f"{table}_columns")
    write_columns(columns, tmp_path / "columns.parquet")
    write_parquet(pd.DataFrame(columns), tmp_path / "pandas.parquet")
    ours = pq.read_table(tmp_path / "columns.parquet")
    theirs = pq.read_table(tmp_path / "pandas.parquet").replace_schema_metadata(None)
    assert ours.schema.equals(theirs.schema)
    assert ours.equals(theirs)  # values, and NaN written as null as pandas writes it
    # pandas writes NaN as null; these tables have both kinds of float column.
    nulls = [theirs.column(name).null_count for name in theirs.column_names]
    assert 0 < sum(n > 0 for n in nulls) < len(nulls)
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "columns.parquet"), getattr(mixed, table)
    )


def test_arrow_array_types_and_refusals():
    assert str(arrow_array(["a", "bé", ""]).type) == "large_string"
    assert arrow_array(["a", "bé", ""]).to_pylist() == ["a", "bé", ""]
    flags = np.array([True, False, True, True, False, False, False, False, True])
    assert arrow_array(flags).to_pylist() == flags.tolist()  # more than one byte of bits
    assert arrow_array(np.array([1.0, np.nan, -np.inf])).to_pylist() == [1.0, None, -np.inf]
    assert arrow_array(np.arange(3)).to_pylist() == [0, 1, 2]
    with pytest.raises(TypeError, match="dtype float32"):
        arrow_array(np.zeros(2, dtype=np.float32))
    with pytest.raises(TypeError, match="one-dimensional"):
        arrow_array(np.zeros((2, 2)))
