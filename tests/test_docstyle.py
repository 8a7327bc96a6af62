"""Docstrings stay in the numpydoc style the API reference renders (issue 14).

docs/conf.py reads docstrings with napoleon's numpy parser only: a
Google-style section (``Args:``) would be shown as plain text, and a
malformed numpydoc section (a parameter without a type, a stale name) as a
wrong table, both silently. ruff (pydocstyle, numpy convention) checks the
layout of the sections; these tests check what it cannot: no Google-style
section is left, numpydoc's validator accepts every docstring of the
packages, and every public function, class and method documents each
parameter in a Parameters section and what it returns in a Returns one.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import re
from pathlib import Path
from types import ModuleType

import numpydoc.validate
import pytest
from numpydoc.docscrape import NumpyDocString

import granular_crack

PACKAGES = ("granular_crack", "granular_crack_qlaws", "granular_crack_geometry")

# A Google-style section header: a section name and a colon alone on a line.
GOOGLE_SECTION = re.compile(
    r"^\s*(Args|Arguments|Keyword Args|Keyword Arguments|Parameters|Other Parameters|Returns?|"
    r"Raises|Yields?|Attributes|Examples?|Notes?|Warnings?|Warns|See Also|References|Todo|Methods):\s*$",
    re.MULTILINE,
)

# numpydoc's checks that hold for every docstring of the packages (numpydoc.validate.ERROR_MSGS).
# Not checked: GL01/GL02 (the summary starts on the line of the quotes, as ruff's D212 layout
# has it), ES01/SA01/EX01 (an extended summary, See Also and Examples are welcome, not
# required), SS05 (summaries say what a function gives), PR08/PR09/RT04/RT05 (a description
# may start with a literal, ``"numba"`` ...), and PR01/RT01 (every parameter and the return
# documented), which test_public_names_document_their_parameters asks of the names scripts
# import from granular_crack, and of every docstring that has a Parameters section.
CHECKS = {
    "GL03",  # a double line break
    "GL05",  # tabs
    "GL06",  # an unknown section (a misspelt or Google-style one)
    "GL07",  # sections in the wrong order
    "GL10",  # a reST directive without its two colons
    "SS01",  # no summary
    "SS03",  # a summary without its final period
    "PR02",  # a documented parameter the signature does not have (a stale name)
    "PR03",  # parameters documented in another order than the signature's
    "PR04",  # a parameter without a type
    "PR05",  # a type ending with a period
    "PR06",  # "integer", "string", "boolean" for int, str, bool
    "PR07",  # a parameter without a description
    "PR10",  # no space before the colon of "name : type"
    "RT03",  # a return value without a description
}


def _modules() -> list[ModuleType]:
    out = []
    for top in PACKAGES:
        package = importlib.import_module(top)
        out.append(package)
        for info in pkgutil.walk_packages(package.__path__, top + "."):
            out.append(importlib.import_module(info.name))
    return out


def _documented_objects() -> list[str]:
    """Import paths of the functions, classes and methods defined in the packages' modules."""
    names = []
    for module in _modules():
        for name, obj in vars(module).items():
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue  # numba dispatchers, constants, imported modules
            if obj.__module__ != module.__name__ or name.startswith("__"):
                continue
            path = f"{module.__name__}.{name}"
            names.append(path)
            if inspect.isclass(obj):
                for member, value in vars(obj).items():
                    if member.startswith("__"):
                        continue
                    func = getattr(value, "__func__", value)
                    if getattr(func, "__module__", module.__name__) not in (module.__name__, None):
                        continue  # written by the standard library (a NamedTuple's _make, _replace)
                    if inspect.isfunction(value) or isinstance(value, property | classmethod | staticmethod):
                        names.append(f"{path}.{member}")
    return sorted(set(names))


def google_sections(text: str) -> list[str]:
    """The Google-style section headers in ``text``."""
    return [m.group(0).strip() for m in GOOGLE_SECTION.finditer(text)]


def _docstrings(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                out.append((getattr(node, "lineno", 1), doc))
    return out


def test_the_google_section_check_can_fail() -> None:
    google = '"""Run it.\n\n    Args:\n        n: how many.\n\n    Returns:\n        The count.\n    """'
    numpy = "Run it.\n\n    Parameters\n    ----------\n    n : int\n        How many.\n"
    assert google_sections(google) == ["Args:", "Returns:"]
    assert google_sections(numpy) == []


def test_no_google_style_sections_are_left() -> None:
    found = []
    for top in PACKAGES:
        root = Path(importlib.import_module(top).__path__[0])
        for path in sorted(root.rglob("*.py")):
            for line, doc in _docstrings(path):
                found += [f"{path}:{line}: {s}" for s in google_sections(doc)]
    assert not found, "Google-style sections (write them in numpydoc style):\n" + "\n".join(found)


def _errors(name: str, codes: set[str]) -> list[str]:
    result = numpydoc.validate.validate(name)
    return [f"{name}: {code} {message}" for code, message in result["errors"] if code in codes]


def test_the_numpydoc_validation_can_fail() -> None:
    # A documented parameter the function does not take, and one without a type.
    def stale(x: int) -> int:
        """Return it.

        Parameters
        ----------
        x
            The value.
        y : int
            Not a parameter.

        Returns
        -------
        int
            ``x``.
        """
        return x

    result = numpydoc.validate.validate(numpydoc.validate.get_doc_object(stale))
    codes = {code for code, _ in result["errors"]}
    assert {"PR02", "PR04"} <= codes & CHECKS


def test_every_docstring_passes_numpydoc_validation() -> None:
    names = _documented_objects()
    assert len(names) > 200  # the walk found the packages' objects
    errors = [e for name in names for e in _errors(name, CHECKS)]
    assert not errors, "\n".join(errors)


def _parameters(name: str) -> list[str]:
    """The parameters of the object ``name`` that its docstring should document."""
    obj = numpydoc.validate.Validator._load_obj(name)
    target = obj.fget if isinstance(obj, property) else obj
    try:
        signature = inspect.signature(target)
    except (TypeError, ValueError):
        return []
    out = []
    for p in signature.parameters.values():
        if p.name in ("self", "cls"):
            continue
        prefix = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "")
        out.append(prefix + p.name)
    return out


def _documented(name: str) -> tuple[set[str], bool, bool]:
    """Names the docstring documents (Parameters and Attributes), whether it has Parameters and Returns."""
    obj = numpydoc.validate.Validator._load_obj(name)
    # The object's own docstring: an inherited one documents the base's signature.
    own = (obj.fget if isinstance(obj, property) else obj).__doc__
    doc = NumpyDocString(inspect.cleandoc(own or ""))
    names = {
        n.strip() for section in ("Parameters", "Attributes") for p in doc[section] for n in p.name.split(",")
    }
    return names, bool(doc["Parameters"]), bool(doc["Returns"] or doc["Yields"])


def _public_names() -> list[str]:
    """``granular_crack.<name>`` for the functions and classes of ``__all__``, and their public methods."""
    names = []
    for name in granular_crack.__all__:
        obj = getattr(granular_crack, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            names.append(f"granular_crack.{name}")
        if inspect.isclass(obj):
            names += [
                f"granular_crack.{name}.{m}"
                for m, v in vars(obj).items()
                if not m.startswith("_")
                and (inspect.isfunction(v) or isinstance(v, classmethod | staticmethod))
            ]
    return names


@pytest.mark.parametrize("name", _public_names())
def test_public_names_document_their_parameters(name: str) -> None:
    documented, _, has_returns = _documented(name)
    missing = [p for p in _parameters(name) if p not in documented]
    assert not missing, f"{name}: parameters not documented: {missing}"
    obj = numpydoc.validate.Validator._load_obj(name)
    returns = inspect.signature(obj).return_annotation
    if inspect.isfunction(obj) and returns not in ("None", None, inspect.Signature.empty):
        assert has_returns, f"{name}: no Returns section"


def test_a_parameters_section_documents_every_parameter() -> None:
    incomplete = []
    for name in _documented_objects():
        documented, has_parameters, _ = _documented(name)
        if has_parameters:
            missing = [p for p in _parameters(name) if p not in documented]
            if missing:
                incomplete.append(f"{name}: {missing}")
    assert not incomplete, "a Parameters section that leaves parameters out:\n" + "\n".join(incomplete)


# --- every public callable documents its parameters and what it returns ---------------------
#
# "Public": a name without a leading underscore, defined in a module whose dotted path has no
# component with one (so granular_crack._kernels and granular_crack._repr are out), and
# reachable as an attribute of that module: its functions (numba dispatchers through their
# Python function), its classes (their constructor's parameters, documented on the class as
# numpydoc has it), and the methods, classmethods and staticmethods a public class defines.
# Out of scope, and why:
# - dunder and other underscore methods: the trivial ones (__repr__, __eq__ ...) are either
#   generated by attrs or NamedTuple or documented by the protocol they implement, and
#   __init__'s parameters are checked on the class;
# - properties: they take no parameters, and the API reference shows their type hint;
# - a class whose constructor is inherited from outside the packages (an ndarray subclass, an
#   exception without its own __init__): its parameters are the base's, documented there;
# - click commands (granular_crack.cli.main ...): their parameters are documented by their
#   options' help text, which ``--help`` and docs/cli.md show;
# - aliases (a hook assigned as a component's class attribute, Params' mutators bound to one
#   function that raises): they are checked under the name they are defined with.
# An attrs or NamedTuple class may document its fields (which are its constructor's
# parameters) in an Attributes section rather than Parameters: the fields are both, and
# numpydoc renders either as a table.


def _public_modules() -> list[ModuleType]:
    return [m for m in _modules() if not any(part.startswith("_") for part in m.__name__.split("."))]


def _python_function(obj: object) -> object:
    """The Python function of a numba dispatcher, a classmethod or a staticmethod; else ``obj``."""
    if isinstance(obj, classmethod | staticmethod):
        obj = obj.__func__
    return getattr(obj, "py_func", obj)


def _own_constructor(cls: type) -> bool:
    """Whether ``cls``'s ``__init__`` or ``__new__`` is written (or generated) in the packages."""
    for klass in cls.__mro__:
        if "__init__" in vars(klass) or "__new__" in vars(klass):
            return klass.__module__.split(".")[0] in (*PACKAGES, cls.__module__.split(".")[0])
    return False


def public_callables() -> dict[str, object]:
    """Import path -> object for every public function, class and method (see above)."""
    out: dict[str, object] = {}
    for module in _public_modules():
        for name, value in vars(module).items():
            obj = _python_function(value)
            if name.startswith("_") or not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue  # constants, imported modules, click commands
            if obj.__module__ != module.__name__ or obj.__name__ != name:
                continue  # imported from elsewhere, or an alias: checked where it is defined
            path = f"{module.__name__}.{name}"
            out[path] = obj
            if inspect.isclass(obj):
                for member, attribute in vars(obj).items():
                    method = _python_function(attribute)
                    if (
                        not member.startswith("_")
                        and inspect.isfunction(method)
                        and method.__name__ == member  # not an alias (Params.clear = _immutable)
                    ):
                        out[f"{path}.{member}"] = method
    return out


def undocumented(obj: object) -> list[str]:
    """What ``obj``'s docstring leaves out: parameters missing from Parameters, a Returns section.

    numpydoc's Validator reads the signature and the sections, as its PR01 (parameters not
    documented) and RT01 (no Returns section) checks do. A function needs Returns (or Yields)
    when its return annotation is not None, or, without one, when numpydoc finds it returns a
    value.
    """
    validator = numpydoc.validate.Validator(numpydoc.validate.get_doc_object(obj))
    documented = {p.replace("\\", "") for p in validator.doc_all_parameters}
    if inspect.isclass(obj):
        if not _own_constructor(obj):
            return []
        # The docstring's own Attributes section (numpydoc's ClassDoc fills one in from the
        # class's members when the docstring has none).
        attributes = NumpyDocString(inspect.getdoc(obj) or "")["Attributes"]
        documented |= {n.strip() for a in attributes for n in a.name.split(",")}
    problems = [f"PR01 {p}" for p in validator.signature_parameters if p not in documented]
    if inspect.isfunction(obj) and not (validator.returns or validator.yields):
        annotation = inspect.signature(obj).return_annotation
        if annotation is inspect.Signature.empty:
            returns = validator.method_returns_something
        else:
            returns = annotation not in (None, "None", "NoReturn", "Never")
        if returns:
            problems.append("RT01 no Returns section")
    return problems


def test_the_parameter_check_can_fail() -> None:
    def prose(n: int, *, scale: float = 1.0) -> float:
        """Scale it.

        ``n`` is how many grains, and ``scale`` the unit of force; returns their product.
        """
        return n * scale

    def sections(n: int, *, scale: float = 1.0) -> float:
        """Scale it.

        Parameters
        ----------
        n : int
            How many grains.
        scale : float, optional
            The unit of force.

        Returns
        -------
        float
            ``n * scale``.
        """
        return n * scale

    class Prose:
        """A pile of ``n`` grains."""

        def __init__(self, n: int) -> None:
            self.n = n

    assert undocumented(prose) == ["PR01 n", "PR01 scale", "RT01 no Returns section"]
    assert undocumented(sections) == []
    assert undocumented(Prose) == ["PR01 n"]


# Public callables whose docstrings still describe their parameters in prose. This list only
# shrinks: the test below fails on a name that is flagged but not listed, and on a listed name
# that is no longer flagged (take it off).
NOT_YET_CONVERTED: frozenset[str] = frozenset()


def test_every_public_callable_documents_its_parameters() -> None:
    callables = public_callables()
    assert len(callables) > 300  # the walk found the packages' public surface
    flagged = {name: problems for name, obj in callables.items() if (problems := undocumented(obj))}
    new = {name: flagged[name] for name in sorted(set(flagged) - NOT_YET_CONVERTED)}
    assert not new, "undocumented parameters or return (numpydoc sections):\n" + "\n".join(
        f"{name}: {', '.join(problems)}" for name, problems in new.items()
    )
    converted = sorted(NOT_YET_CONVERTED - set(flagged))
    assert not converted, "now documented: take them off NOT_YET_CONVERTED:\n" + "\n".join(converted)
