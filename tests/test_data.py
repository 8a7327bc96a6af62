"""Runs as pandas / xarray objects, sweeps as one table, the reprs, and morphology of arrays."""

from __future__ import annotations

import html
import re
import sys

import attrs
import numpy as np
import pytest

import granular_crack as gc
from granular_crack import analysis, registry
from granular_crack.io import save
from granular_crack.sweep import Sweep, execute

pd = pytest.importorskip("pandas")
xr = pytest.importorskip("xarray")

COLUMNS = ("force", "force_after", "sizes", "sweeps", "cracked_fraction", "trigger")


@pytest.fixture(scope="module")
def result() -> gc.Result:
    return gc.simulate(
        gc.Scene(width=16, height=12, alpha=0.9, beta=0.25, seed=3, max_avalanches=40, snapshot_every=15)
    )


def test_dataframe_is_the_result_columns_indexed_by_avalanche(result: gc.Result) -> None:
    df = result.to_dataframe()
    assert df.index.name == "t"
    assert df.index.tolist() == list(range(1, result.n_avalanches + 1))
    assert tuple(df.columns) == COLUMNS
    for name in COLUMNS:
        np.testing.assert_array_equal(df[name].to_numpy(), getattr(result, name))
        assert df[name].dtype == getattr(result, name).dtype
    # Avalanche t is row t-1 of the arrays: the labels say so.
    assert df.loc[5, "sizes"] == result.sizes[4]


def test_xarray_dataset(result: gc.Result) -> None:
    ds = result.to_xarray()
    assert ds["t"].values.tolist() == list(range(1, result.n_avalanches + 1))
    for name in COLUMNS:
        assert ds[name].dims == ("t",)
        np.testing.assert_array_equal(ds[name].values, getattr(result, name))
    assert ds["crack_time"].dims == ("row", "col")
    assert ds["crack_time"].shape == (12, 16)
    np.testing.assert_array_equal(ds["crack_time"].values, result.crack_time)
    assert result.snapshots is not None
    assert ds["stress"].dims == ("snapshot", "row", "col")
    np.testing.assert_array_equal(ds["snapshot"].values, result.snapshots.avalanche)
    np.testing.assert_array_equal(ds["stress"].values, result.snapshots.stress)
    assert (ds.attrs["width"], ds.attrs["alpha"], ds.attrs["seed"]) == (16, 0.9, 3)
    assert ds.attrs["backend"] == result.backend and ds.attrs["stop_reason"] == result.stop_reason
    assert ds.attrs["update"] == result.update != ""  # which path ran (was missing)
    # The attributes rebuild the scene, and none is a type netCDF cannot store.
    from granular_crack.scenefile import scene_from_toml

    assert scene_from_toml(ds.attrs["scene_toml"]) == result.scene
    assert all(isinstance(v, int | float | str) and not isinstance(v, bool) for v in ds.attrs.values())
    # Labels select avalanches: the force of avalanche 10 is row 9.
    assert float(ds.force.sel(t=10)) == result.force[9]


def test_xarray_without_crack_map() -> None:
    r = gc.simulate(
        gc.Scene(width=8, height=6, alpha=0.5, beta=0.5, seed=1, max_avalanches=10, crack_map=False)
    )
    ds = r.to_xarray()
    assert "crack_time" not in ds and ds.sizes["t"] == r.n_avalanches
    assert ds.attrs["crack_map"] == 0


@pytest.mark.parametrize(("module", "call"), [("pandas", "to_dataframe"), ("xarray", "to_xarray")])
def test_missing_extra_names_it(
    result: gc.Result, monkeypatch: pytest.MonkeyPatch, module: str, call: str
) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # import now raises ImportError
    with pytest.raises(ImportError, match=rf"needs {module}.*granular-crack\[data\]"):
        getattr(result, call)()


def test_load_ensemble_of_a_sweep(tmp_path) -> None:
    sweep = Sweep.from_toml(
        """
        [scene]
        width = 10
        height = 8
        alpha = 0.9
        max_avalanches = 12
        [grid]
        beta = [0.2, 0.8]
        [seeds]
        list = [2, 1]
        """,
        directory=tmp_path / "out",
    )
    execute(sweep, workers=1, pooled=False)
    df = gc.load_ensemble(tmp_path / "out")
    results = {r.path.stem: gc.load(r.path) for r in sweep.runs()}
    assert len(df) == sum(r.n_avalanches for r in results.values())
    assert list(df.columns) == ["run", "width", "height", "alpha", "beta", "seed", "t", *COLUMNS]
    # Sorted by the scene fields, then t.
    assert list(df.groupby(["beta", "seed"], sort=False).size().index) == [
        (0.2, 1), (0.2, 2), (0.8, 1), (0.8, 2),
    ]  # fmt: skip
    for run, r in results.items():
        part = df[df.run == run]
        assert (part.beta == r.scene.beta).all() and (part.seed == r.seed).all()
        assert part.t.tolist() == list(range(1, r.n_avalanches + 1))
        for name in COLUMNS:
            np.testing.assert_array_equal(part[name].to_numpy(), getattr(r, name))


def test_load_ensemble_adds_the_fields_that_vary(tmp_path) -> None:
    base = gc.Scene(width=8, height=6, alpha=0.9, beta=0.25, seed=1, max_avalanches=5)
    for i, scene in enumerate([base, attrs.evolve(base, threshold=2.0)]):
        save(gc.simulate(scene), tmp_path / f"r{i}.h5")
    df = gc.load_ensemble(tmp_path)
    assert "threshold" in df.columns and "max_avalanches" not in df.columns
    assert sorted(df.threshold.unique()) == [1.0, 2.0]


def test_load_ensemble_errors(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="is not a folder"):
        gc.load_ensemble(tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match=r"no run files \(\*\.h5\)"):
        gc.load_ensemble(tmp_path)
    (tmp_path / "bad.h5").write_bytes(b"not hdf5")
    with pytest.raises(ValueError, match=r"bad\.h5"):
        gc.load_ensemble(tmp_path)


def test_scene_repr_is_short_and_a_valid_call() -> None:
    scene = gc.Scene(
        width=30, height=20, alpha=0.9, beta=0.25, seed=7, max_avalanches=100, q_params={"a": 2.0}
    )
    text = repr(scene)
    assert text == (
        "Scene(width=30, height=20, alpha=0.9, beta=0.25, seed=7, max_avalanches=100, q_params={'a': 2.0})"
    )
    assert eval(text, {"Scene": gc.Scene}) == scene
    assert eval(repr(gc.Scene(width=5, height=5, alpha=0, beta=0)), {"Scene": gc.Scene}) == gc.Scene(
        width=5, height=5, alpha=0, beta=0
    )
    page = scene._repr_html_()
    assert "max_avalanches" in page and "<details>" in page
    # Defaults are collapsed, not dropped.
    assert page.index("tie_tol") > page.index("<details>")


def test_result_repr_is_short(result: gc.Result) -> None:
    text = repr(result)
    assert len(text) < 300, text
    assert f"{result.n_avalanches} avalanches" in text and "seed=3" in text and "array" not in text
    page = result._repr_html_()
    assert re.search(r"<img src='data:image/png;base64,[A-Za-z0-9+/=]+'", page)
    assert f"<code>{result.n_avalanches}</code>" in page
    assert html.escape(repr(result.scene.alpha)) in page


def test_component_html_names_interface_and_parameters() -> None:
    from granular_crack.components import build

    c = build(gc.Scene(width=8, height=6, alpha=0.9, beta=0.25))
    page = c.crack._repr_html_()
    assert "crack rule" in page and "alpha" in page and "0.9" in page
    assert "rotated-square" in html.unescape(c.lattice._repr_html_())


def test_morphology_of_an_array_equals_that_of_the_result(result: gc.Result) -> None:
    assert analysis.morphology(result.crack_time) == pytest.approx(analysis.morphology(result), nan_ok=True)
    # One cluster: two cracked diagonal neighbours; grains side by side do not touch.
    ct = np.zeros((4, 6), dtype=np.int64)
    ct[0, 2] = ct[1, 2] = 1  # rows 0 and 1 are offset by half a grain: diagonal contact
    ct[3, 0] = ct[3, 1] = 2
    m = analysis.morphology(ct)
    assert (m["cracked"], m["clusters"], m["largest"]) == (4, 3, 2)
    with pytest.raises(ValueError, match="crack map"):
        analysis.morphology(np.array(["a", "b"]))


def test_morphology_of_a_result_needs_only_its_lattice(monkeypatch: pytest.MonkeyPatch) -> None:
    # A scene naming a plugin q law, read where no plugin is installed.
    scene = gc.Scene(width=8, height=6, alpha=0.9, beta=0.25, max_avalanches=5)
    r = gc.simulate(scene)
    plugin_scene = attrs.evolve(scene, q_distribution="no-such-law-installed")
    r = attrs.evolve(r, scene=plugin_scene)
    monkeypatch.setattr(registry, "_REGISTRY", registry.Registry(load_entry_points=False))
    assert analysis.morphology(r)["cracked"] == int(np.count_nonzero(r.crack_time))
    with pytest.raises(registry.UnknownComponentError):
        analysis.morphology(attrs.evolve(r, scene=attrs.evolve(plugin_scene, lattice="no-such-lattice")))
