"""One schema for the per-avalanche columns (granular_crack.columns), used everywhere."""

from __future__ import annotations

import attrs
import h5py
import numpy as np
import pytest

import granular_crack as gc
from granular_crack import columns, io
from granular_crack.engine.checkpoint import Checkpointed
from granular_crack.engine.trace import Trace
from granular_crack.recorder import AvalancheRecorder

SCENE = gc.Scene(width=12, height=10, alpha=0.8, beta=0.3, seed=5, max_avalanches=40)


def test_trace_and_result_declare_exactly_the_schema() -> None:
    trace_fields = [f.name for f in attrs.fields(Trace) if f.name != "stop_reason"]
    assert tuple(trace_fields) == columns.NAMES
    result = gc.simulate(SCENE)
    for column in columns.AVALANCHE_COLUMNS:
        assert getattr(result, column.name).dtype == column.dtype, column.name
        assert column.name in (gc.Result.__doc__ or ""), column.name
    assert tuple(AvalancheRecorder().record(result)) == columns.NAMES


def test_a_class_that_drifts_from_the_schema_is_refused() -> None:
    with pytest.raises(TypeError, match="differ from the schema"):
        columns.check_fields(Trace, columns.NAMES[:-1])
    with pytest.raises(TypeError, match="exactly the columns"):
        Trace.empty(3).record(1, force=1.0)


def test_run_files_store_the_schema_and_old_files_without_units_still_load(tmp_path) -> None:  # type: ignore[no-untyped-def]
    result = gc.simulate(SCENE)
    path = gc.save(result, tmp_path / "run.h5")
    with h5py.File(path, "r+") as h5:
        assert tuple(h5["avalanches"]) == tuple(sorted(columns.NAMES))
        for column in columns.AVALANCHE_COLUMNS:
            dataset = h5["avalanches"][column.name]
            assert dataset.dtype == column.dtype
            assert dataset.attrs["unit"] == column.unit
            assert dataset.attrs["description"] == column.description
            # What a file written before the units were stored looks like.
            del dataset.attrs["unit"], dataset.attrs["description"]
    back = gc.load(path)
    for name in columns.NAMES:
        np.testing.assert_array_equal(getattr(back, name), getattr(result, name))
    assert io.COLUMNS == columns.DTYPES


def test_a_run_file_missing_a_column_names_the_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = gc.save(gc.simulate(SCENE), tmp_path / "run.h5")
    with h5py.File(path, "r+") as h5:
        del h5["avalanches/trigger"]
    with pytest.raises(ValueError, match=r"run\.h5: damaged run file.*trigger"):
        gc.load(path)


def test_checkpoints_store_the_schema_columns(tmp_path) -> None:  # type: ignore[no-untyped-def]
    run = Checkpointed(SCENE)
    run.advance(10)
    path = run.save(tmp_path / "run.ckpt")
    with h5py.File(path, "r") as h5:
        assert set(h5["trace"]) == set(columns.NAMES)
    again = Checkpointed.restore(path, SCENE)
    for name in columns.NAMES:
        np.testing.assert_array_equal(getattr(again.trace, name)[:10], getattr(run.trace, name)[:10])
