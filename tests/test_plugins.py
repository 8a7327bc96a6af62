"""The plugin system: every hook, the registry's errors, entry points, the CLI listing, parameters."""

from __future__ import annotations

import inspect
import json
import pickle
import textwrap
import warnings
from pathlib import Path

import attrs
import numpy as np
import pluggy
import pytest
from click.testing import CliRunner

import granular_crack as gc
from granular_crack import hookspecs
from granular_crack import registry as registry_module
from granular_crack.cli import main
from granular_crack.crack import CrackRule, ThresholdCrackRule
from granular_crack.crack.threshold import reroute
from granular_crack.engine import BackendFallbackWarning
from granular_crack.lattice import Lattice, LatticeGraph, RotatedSquareLattice
from granular_crack.loading import LoadingProtocol
from granular_crack.parameters import Params
from granular_crack.recorder import Recorder
from granular_crack.registry import (
    DISABLE_ENV,
    INTERFACES,
    DuplicateComponentError,
    InvalidPluginError,
    PluginLoadError,
    Registry,
    Source,
    UnknownComponentError,
)
from granular_crack.testing import make_distribution
from granular_crack.transfer import QDistribution, TransferRule

SMALL = dict(width=8, height=8, alpha=0.9, beta=0.25, seed=1)
ROOT = Path(__file__).resolve().parents[1]


# -- one component of each interface, for the hook tests -----------------------------------------


@attrs.frozen
class ToyLattice(Lattice):
    name = "toy-lattice"
    scene_parameters = ("height",)
    width: int = 4
    height: int = 3

    def graph(self) -> LatticeGraph:
        return RotatedSquareLattice(self.width, self.height).graph()


@attrs.frozen
class ToyTransfer(TransferRule):
    name = "toy-transfer"

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.random(n)


@attrs.frozen
class ToyQ(QDistribution):
    name = "toy-q"
    value: float = 0.5

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.value + 0.2 * (rng.random(n) - 0.5)


@attrs.frozen
class PythonOnlyCrackRule(CrackRule):
    """The paper's rule written without a compiled path."""

    name = "toy-crack"
    scene_parameters = ("alpha",)
    alpha: float = 0.9

    def thresholds(self, graph: LatticeGraph, rng: np.random.Generator) -> np.ndarray:
        return np.ones(graph.n_grains)

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        return ~state.cracked & (state.scale * state.stress >= state.thresholds * (1 - 1e-12))

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        g_ = state.graph
        for g in grains.tolist():
            state.f[g_.column[g]] *= self.alpha
            for j in range(g_.parent_ptr[g], g_.parent_ptr[g + 1]):
                reroute(state, int(g_.parent_idx[j]), int(g_.parent_edge[j]), g, stream)


@attrs.frozen
class ToyLoading(LoadingProtocol):
    name = "toy-loading"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        ratio = np.where(state.cracked, 0.0, state.stress / state.thresholds)
        trigger = int(np.argmax(ratio))
        if not ratio[trigger] > 0:
            return -1
        state.scale = float(1.0 / ratio[trigger])
        return trigger


@attrs.frozen
class ToyRecorder(Recorder):
    name = "toy-recorder"

    def record(self, result: gc.Result) -> dict:
        return {"n": result.n_avalanches}


TOYS = {
    "lattice": ToyLattice,
    "transfer": ToyTransfer,
    "q_distribution": ToyQ,
    "crack": PythonOnlyCrackRule,
    "loading": ToyLoading,
    "recorder": ToyRecorder,
}


class ToyPlugin:
    """Implements every hook."""

    @gc.hookimpl
    def register_lattices(self) -> list:
        return [ToyLattice]

    @gc.hookimpl
    def register_transfer_rules(self) -> list:
        return [ToyTransfer]

    @gc.hookimpl
    def register_q_distributions(self) -> list:
        return [ToyQ]

    @gc.hookimpl
    def register_crack_rules(self) -> list:
        return [PythonOnlyCrackRule]

    @gc.hookimpl
    def register_loading_protocols(self) -> list:
        return [ToyLoading]

    @gc.hookimpl
    def register_recorders(self) -> list:
        return [ToyRecorder]


@pytest.fixture(autouse=True)
def fresh_process_registry():  # type: ignore[no-untyped-def]
    """Tests here change the installed plugins: rebuild the process-wide registry around each."""
    registry_module.reset_registry()
    yield
    registry_module.reset_registry()


@pytest.fixture
def registry() -> Registry:
    """A fresh registry with the built-ins and no entry points."""
    return Registry(load_entry_points=False)


@pytest.fixture
def fake_dists(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):  # type: ignore[no-untyped-def]
    """Make fake distributions visible to the registry instead of the installed ones."""
    dists: list = []
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry_module, "_distributions", lambda: list(dists))
    monkeypatch.delenv(DISABLE_ENV, raising=False)

    def add(name: str, entry_points: dict[str, str], files: dict[str, str], version: str = "1.2.3"):  # type: ignore[no-untyped-def]
        dist = make_distribution(tmp_path / name, name, version, entry_points, files)
        monkeypatch.syspath_prepend(str(tmp_path / name))
        dists.append(dist)
        return dist

    return add


def _module(source: str) -> str:
    return textwrap.dedent(source)


# -- the hooks ---------------------------------------------------------------------------------


def test_every_hook_specification_is_an_interface_and_documented() -> None:
    specs = {n for n, f in inspect.getmembers(hookspecs, inspect.isfunction) if n.startswith("register_")}
    assert specs == {i.hook for i in INTERFACES.values()}
    doc = (ROOT / "docs" / "plugins.md").read_text()
    for name in specs:
        assert f"`{name}`" in doc, f"hook {name} is not documented in docs/plugins.md"
        assert getattr(hookspecs, name).__doc__


@pytest.mark.parametrize("key", sorted(INTERFACES))
def test_each_hook_registers_a_component(registry: Registry, key: str) -> None:
    registry.register(ToyPlugin(), name="toy", source=Source("toy-dist", "9.9"))
    cls = TOYS[key]
    assert registry.get(key, cls.name) is cls
    entry = next(e for e in registry.entries(key) if e.name == cls.name)
    assert (entry.distribution, entry.version, entry.plugin) == ("toy-dist", "9.9", "toy")
    # The built-ins stay next to it.
    assert len(registry.names(key)) == 1 + len(Registry(load_entry_points=False, builtins=True).names(key))


def test_the_builtins_come_through_the_same_hooks(registry: Registry) -> None:
    bare = Registry(load_entry_points=False, builtins=False)
    assert all(not bare.names(key) for key in INTERFACES)
    with pytest.raises(UnknownComponentError, match="lattice='rotated-square' is not a known lattice"):
        gc.simulate(gc.Scene(**SMALL), registry=bare)
    bare.register(gc.builtins, name="granular_crack.builtins")
    assert bare.names("lattice") == ["rotated-square"]
    for key in INTERFACES:
        assert registry.names(key) == bare.names(key)
        assert all(e.distribution == "granular-crack" for e in registry.entries(key))


def test_a_scene_of_toy_components_runs_with_the_default_engine(registry: Registry) -> None:
    registry.register(ToyPlugin(), name="toy")
    scene = gc.Scene(
        **SMALL, max_cracked_fraction=0.5, lattice="toy-lattice", lattice_params={"width": 5},
        q_distribution="toy-q", q_params={"value": 0.3}, crack="toy-crack", loading="toy-loading",
    )  # fmt: skip
    # Every method of the toy rule and protocol is plain Python: the compiled engine runs them all
    # at their events, with the reference backend's run.
    with warnings.catch_warnings():
        warnings.simplefilter("error", BackendFallbackWarning)
        result = gc.simulate(scene, registry=registry, strict=True)
    assert result.backend == "numba"
    assert result.update.endswith(", python at_threshold()/select(), python crack(), python load()")
    reference = gc.simulate(scene, registry=registry, backend="reference")
    np.testing.assert_array_equal(result.crack_time, reference.crack_time)
    np.testing.assert_array_equal(result.sizes, reference.sizes)
    assert result.stop_reason == reference.stop_reason == "max_cracked_fraction"
    assert result.crack_time.shape == (8, 5)  # the width from lattice_params, the height from the scene
    rec = registry.get("recorder", "toy-recorder")()
    assert rec.record(result) == {"n": result.n_avalanches}


def test_a_python_crack_rule_gives_the_same_run_as_the_compiled_one(registry: Registry) -> None:
    registry.register(ToyPlugin(), name="toy")
    scene = gc.Scene(**SMALL, max_avalanches=30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BackendFallbackWarning)
        python = gc.simulate(attrs.evolve(scene, crack="toy-crack"), registry=registry)
    compiled = gc.simulate(scene, registry=registry)
    assert compiled.backend == "numba"
    np.testing.assert_array_equal(python.crack_time, compiled.crack_time)
    np.testing.assert_array_equal(python.force, compiled.force)


def test_builtin_recorders(registry: Registry) -> None:
    result = gc.simulate(gc.Scene(**SMALL, max_avalanches=4))
    assert registry.get("recorder", "summary")().record(result)["avalanches"] == 4
    assert registry.get("recorder", "avalanches")().record(result)["sizes"].shape == (4,)
    assert registry.get("recorder", "crack-map")().record(result)["crack_time"].shape == (8, 8)


# -- the registry's errors ----------------------------------------------------------------------


def test_an_unknown_name_lists_the_available_names() -> None:
    with pytest.raises(
        ValueError, match=r"lattice='hexagonal' is not a known lattice: available are .*rotated-square"
    ):
        gc.simulate(gc.Scene(**SMALL, lattice="hexagonal"))
    with pytest.raises(
        ValueError, match=r"q_distribution='gauss' is not a known q distribution: available are .*uniform"
    ):
        gc.simulate(gc.Scene(**SMALL, q_distribution="gauss"))
    for key in ("transfer", "crack", "loading"):
        with pytest.raises(UnknownComponentError, match=rf"{key}='nope' is not a known .*: available are"):
            gc.simulate(gc.Scene(**SMALL, **{key: "nope"}))


def test_two_plugins_registering_one_name_name_both_distributions(fake_dists) -> None:  # type: ignore[no-untyped-def]
    for dist, mod in (("twin-a", "twin_a_mod"), ("twin-b", "twin_b_mod")):
        fake_dists(dist, {"laws": mod}, {f"{mod}.py": _module("""
            import numpy as np
            from granular_crack import hookimpl
            from granular_crack.transfer import QDistribution

            class Twin(QDistribution):
                name = "twin"
                def sample(self, rng, n):
                    return np.full(n, 0.5)

            @hookimpl
            def register_q_distributions():
                return [Twin]
            """)})  # fmt: skip
    reg = Registry()
    with pytest.raises(DuplicateComponentError) as err:
        reg.get("q_distribution", "twin")
    message = str(err.value)
    assert "q distribution 'twin' is registered twice" in message
    assert "distribution 'twin-a'" in message and "distribution 'twin-b'" in message
    assert "twin_a_mod.Twin" in message and "twin_b_mod.Twin" in message


def test_a_plugin_reusing_a_builtin_name_is_a_duplicate(registry: Registry) -> None:
    class Uniform(ToyQ):
        name = "uniform"

    class Plugin:
        @gc.hookimpl
        def register_q_distributions(self) -> list:
            return [Uniform]

    registry.register(Plugin(), name="copycat", source=Source("copycat-dist", "0.1"))
    with pytest.raises(DuplicateComponentError, match=r"'granular-crack'.*'copycat-dist'"):
        gc.simulate(gc.Scene(**SMALL), registry=registry)


def test_a_plugin_failing_to_import_names_distribution_and_entry_point(fake_dists) -> None:  # type: ignore[no-untyped-def]
    fake_dists("broken-grains", {"broken": "broken_grains_mod.plugin"}, {
        "broken_grains_mod/__init__.py": "",
        "broken_grains_mod/plugin.py": "import a_module_that_does_not_exist\n",
    })  # fmt: skip
    with pytest.raises(PluginLoadError) as err:
        Registry()
    message = str(err.value)
    assert "plugin distribution 'broken-grains' (1.2.3) failed to load" in message
    assert "entry point 'broken' = 'broken_grains_mod.plugin' in group 'granular_crack'" in message
    assert "ModuleNotFoundError" in message and "a_module_that_does_not_exist" in message
    assert DISABLE_ENV in message
    out = CliRunner().invoke(main, ["plugins"])
    assert out.exit_code == 1
    assert "'broken-grains'" in out.output and "Traceback" not in out.output


def test_every_command_reports_a_broken_plugin_in_one_line(fake_dists, monkeypatch, tmp_path) -> None:  # type: ignore[no-untyped-def]
    fake_dists("broken-grains", {"broken": "broken_grains_mod2"}, {
        "broken_grains_mod2.py": "import a_module_that_does_not_exist\n",
    })  # fmt: skip
    monkeypatch.setattr(registry_module, "_REGISTRY", None)  # the process-wide one, built afresh
    scene = tmp_path / "s.toml"
    scene.write_text("width = 5\nheight = 5\nalpha = 0.5\nbeta = 0.5\nmax_avalanches = 3\n")
    for args in (
        ["run", "--width", "5", "--height", "5", "--avalanches", "3"],
        ["scene", "check", str(scene)],
    ):
        out = CliRunner().invoke(main, args)
        assert out.exit_code == 1, (args, out.output)
        assert "plugin error" in out.output and "'broken-grains'" in out.output, out.output
        assert out.exception is None or isinstance(out.exception, SystemExit)


def test_a_hookimpl_matching_no_spec_fails_loudly(registry: Registry) -> None:
    class Misspelt:
        @gc.hookimpl
        def register_lattice(self) -> list:  # no final "s"
            return [ToyLattice]

    with pytest.raises(pluggy.PluginValidationError, match="unknown hook 'register_lattice'"):
        registry.register(Misspelt(), name="misspelt")
    assert not registry.manager.has_plugin("misspelt")


def test_a_misspelt_hook_in_an_entry_point_names_the_distribution(fake_dists) -> None:  # type: ignore[no-untyped-def]
    fake_dists("typo-grains", {"typo": "typo_grains_mod"}, {"typo_grains_mod.py": _module("""
        from granular_crack import hookimpl

        @hookimpl
        def register_crack_rule():
            return []
        """)})  # fmt: skip
    with pytest.raises(
        pluggy.PluginValidationError, match=r"'typo-grains'.*'typo'.*unknown hook 'register_crack_rule'"
    ):
        Registry()


def test_the_environment_variable_switches_off_entry_point_autoloading(fake_dists, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    fake_dists("extra-grains", {"extra": "extra_grains_mod"}, {"extra_grains_mod.py": _module("""
        import numpy as np
        from granular_crack import hookimpl
        from granular_crack.transfer import QDistribution

        class Half(QDistribution):
            name = "half"
            def sample(self, rng, n):
                return np.full(n, 0.5)

        @hookimpl
        def register_q_distributions():
            return [Half]
        """)})  # fmt: skip
    assert "half" in Registry().names("q_distribution")
    monkeypatch.setenv(DISABLE_ENV, "1")
    assert Registry().names("q_distribution") == ["uniform"]
    with pytest.raises(UnknownComponentError, match="available are uniform"):
        gc.simulate(gc.Scene(**SMALL, q_distribution="half"))
    out = CliRunner().invoke(main, ["plugins"])
    assert "switched off" in out.output and "half" not in out.output


def test_a_hook_returning_something_else_than_classes_is_an_error(registry: Registry) -> None:
    class NotAClass:
        @gc.hookimpl
        def register_lattices(self) -> list:
            return [RotatedSquareLattice(width=3, height=3)]

    registry.register(NotAClass(), name="wrong", source=Source("wrong-dist", "0"))
    with pytest.raises(
        InvalidPluginError, match=r"'wrong-dist'.*not a subclass of granular_crack.lattice.Lattice"
    ):
        registry.get("lattice", "rotated-square")


def test_a_component_without_a_name_is_an_error(registry: Registry) -> None:
    class Nameless(ToyQ):
        name = ""

    class Plugin:
        @gc.hookimpl
        def register_q_distributions(self) -> list:
            return [Nameless]

    registry.register(Plugin(), name="nameless")
    with pytest.raises(InvalidPluginError, match="has no `name`"):
        registry.names("q_distribution")


def test_an_unknown_interface_is_an_error(registry: Registry) -> None:
    with pytest.raises(
        ValueError, match="interface='lattices' is not allowed: interface must be one of lattice"
    ):
        registry.get("lattices", "rotated-square")


# -- entry points and the CLI listing -------------------------------------------------------------


def test_an_entry_point_plugin_is_listed_and_used(fake_dists) -> None:  # type: ignore[no-untyped-def]
    fake_dists("listed-grains", {"listed": "listed_grains_mod"}, {"listed_grains_mod.py": _module("""
        import attrs
        import numpy as np
        from granular_crack import hookimpl
        from granular_crack.transfer import QDistribution

        @attrs.frozen
        class Fixed(QDistribution):
            name = "fixed"
            q: float = 0.5
            def sample(self, rng, n):
                return np.full(n, self.q)

        @hookimpl
        def register_q_distributions():
            return [Fixed]
        """)}, version="4.5.6")  # fmt: skip
    out = CliRunner().invoke(main, ["plugins"])
    assert out.exit_code == 0, out.output
    line = next(ln for ln in out.output.splitlines() if ln.strip().startswith("fixed"))
    assert "listed-grains 4.5.6" in line and "listed_grains_mod.Fixed" in line
    rows = json.loads(CliRunner().invoke(main, ["plugins", "--json"]).output)
    row = next(r for r in rows if r["name"] == "fixed")
    assert row["entry_point"] == "listed = listed_grains_mod" and row["interface"] == "q_distribution"
    small = {**SMALL, "beta": 0.0}
    scene = gc.Scene(**small, max_avalanches=3, q_distribution="fixed", q_params={"q": 0.5})
    result = gc.simulate(scene, registry=Registry())
    reference = gc.simulate(gc.Scene(**small, max_avalanches=3))
    np.testing.assert_array_equal(result.crack_time, reference.crack_time)  # q = 1/2 either way


def test_plugins_lists_every_builtin_with_its_distribution_and_version() -> None:
    out = CliRunner().invoke(main, ["plugins"], env={DISABLE_ENV: "1"})
    assert out.exit_code == 0, out.output
    for interface in INTERFACES.values():
        assert f"{interface.label}s (" in out.output
    for name in ("rotated-square", "q-model", "uniform", "threshold", "extremal", "summary"):
        line = next(ln for ln in out.output.splitlines() if ln.strip().startswith(name + " "))
        assert f"granular-crack {gc.__version__}" in line


def test_installed_plugin_distributions_are_listed() -> None:
    rows = json.loads(CliRunner().invoke(main, ["plugins", "--json"], env={DISABLE_ENV: ""}).output)
    dists = {r["distribution"] for r in rows}
    assert "granular-crack" in dists
    for pyproject in (ROOT / "plugins").glob("*/pyproject.toml"):
        name = pyproject.parent.name
        assert name in dists, f"plugins/{name} is not installed (pip install -e plugins/{name})"


# -- component parameters in the scene ----------------------------------------------------------


def test_component_parameters_are_immutable_hashable_and_plain() -> None:
    scene = gc.Scene(**SMALL, q_params={"a": 2.0, "name": "x", "flag": True, "none": None})
    assert isinstance(scene.q_params, Params) and isinstance(scene.q_params, dict)
    assert scene.q_params == {"a": 2.0, "name": "x", "flag": True, "none": None}
    with pytest.raises(TypeError, match="immutable"):
        scene.q_params["a"] = 3.0  # type: ignore[index]
    with pytest.raises(TypeError, match="immutable"):
        scene.q_params.update(a=3.0)
    same = gc.Scene(**SMALL, q_params={"none": None, "flag": True, "name": "x", "a": 2.0})
    assert hash(scene) == hash(same) and scene == same
    assert gc.Scene(**SMALL).q_params == {} and attrs.evolve(scene, q_params={}).q_params == {}
    assert json.loads(json.dumps(attrs.asdict(scene)))["q_params"]["a"] == 2.0
    assert pickle.loads(pickle.dumps(scene)) == scene


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ([1, 2], r"q_params=\[1, 2\] is not allowed: q_params must be a mapping"),
        ({1: 2.0}, r"q_params=\{1: 2.0\} is not allowed: key 1 is not a string"),
        ({"a": [1]}, r"q_params\['a'\]=\[1\] must be str, int, float, bool or None"),
    ],
)
def test_bad_component_parameters_name_the_field(value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gc.Scene(**SMALL, q_params=value)


def test_component_parameters_are_checked_by_the_component() -> None:
    with pytest.raises(
        ValueError, match=r"crack_params=\{'alpha': 0.5\} is not allowed: 'alpha' of crack rule"
    ):
        gc.simulate(gc.Scene(**SMALL, crack_params={"alpha": 0.5}))
    with pytest.raises(
        ValueError, match=r"lattice 'rotated-square' has no parameter 'depth'; its parameters are: none"
    ):
        gc.simulate(gc.Scene(**SMALL, lattice_params={"depth": 3}))
    with pytest.raises(ValueError, match=r"loading protocol 'extremal' has no parameter 'rate'"):
        gc.simulate(gc.Scene(**SMALL, loading_params={"rate": 1.0}))
    with pytest.raises(ValueError, match=r"chosen by the scene field q_distribution"):
        gc.simulate(gc.Scene(**SMALL, transfer_params={"distribution": "beta"}))


def test_the_paper_api_is_unchanged() -> None:
    scene = gc.Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=50)
    a, b = gc.simulate(scene), gc.simulate(scene, backend="reference")
    assert (a.backend, b.backend) == ("numba", "reference")
    np.testing.assert_array_equal(a.crack_time, b.crack_time)
    assert isinstance(
        ThresholdCrackRule.from_scene(scene, Registry(load_entry_points=False)), ThresholdCrackRule
    )
