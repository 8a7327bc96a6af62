"""Scene files: a :class:`~granular_crack.scene.Scene` as TOML text, and back.

The schema is the scene itself: every top-level key is a ``Scene`` field of
the same name, and a field that holds a mapping (component parameters such
as ``q_params``) is a TOML table of that name. Nothing here lists the
fields: the loader and the writer walk ``attrs.fields(Scene)``, so a field
added to ``Scene`` is a scene-file key at once. A field left out takes its
default; a field whose value is ``None`` ("no limit") is left out when
writing, since TOML has no null.

Errors are :class:`SceneFileError` (a ``ValueError``) naming the file, the
line where it can be found, the key, the value and what is allowed.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import attrs

from granular_crack.scene import Scene

__all__ = [
    "SceneFileError",
    "fields",
    "load_scene",
    "locate",
    "scene_from_dict",
    "scene_from_toml",
    "scene_to_toml",
    "write_scene",
]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


class SceneFileError(ValueError):
    """A scene file that cannot be a scene: names the key and, where known, the line.

    ``key``, ``line`` and ``source`` are kept as attributes of the same names.

    Parameters
    ----------
    message : str
        What is wrong; the error's text is ``source:line: message``.
    key : str or None, optional
        The offending key (``"q_params.lo"`` for a key in a table), or None.
    line : int or None, optional
        1-based line number in the file, or None where it is not known.
    source : str, optional
        The file name (``"<string>"`` when empty).
    """

    def __init__(
        self, message: str, *, key: str | None = None, line: int | None = None, source: str = ""
    ) -> None:
        where = source or "<string>"
        if line is not None:
            where = f"{where}:{line}"
        super().__init__(f"{where}: {message}")
        self.key = key
        self.line = line
        self.source = source


# --- what kind of value each field takes, read from its annotation ----------


@attrs.frozen
class _Kind:
    base: str  # "int", "float", "str", "bool", "mapping", "list", "any"
    optional: bool


def _kind(field: attrs.Attribute) -> _Kind:  # type: ignore[type-arg]
    """Classify a field by the text of its annotation (robust to unresolved forward references)."""
    text = field.type if isinstance(field.type, str) else repr(field.type)
    text = text.replace("typing.", "").replace("collections.abc.", "")
    optional = bool(re.search(r"\bNone\b|Optional\[", text))
    head = re.sub(r"\|\s*None|None\s*\|", "", text).strip()
    head = re.sub(r"^Optional\[(.*)\]$", r"\1", head).strip()
    name = re.split(r"[\[\s|]", head, maxsplit=1)[0]
    if name in {"Mapping", "dict", "Dict", "MutableMapping", "frozendict"} or "Mapping" in name:
        base = "mapping"
    elif name in {"list", "List", "tuple", "Tuple", "Sequence"}:
        base = "list"
    elif name in {"int", "float", "str", "bool"}:
        base = name
    else:
        default: Any = field.default
        if isinstance(default, attrs.Factory):  # type: ignore[arg-type]
            default = None if default.takes_self else default.factory()
        if isinstance(default, bool):
            base = "bool"
        elif isinstance(default, int):
            base = "int"
        elif isinstance(default, float):
            base = "float"
        elif isinstance(default, str):
            base = "str"
        elif isinstance(default, Mapping):
            base = "mapping"
        else:
            base = "any"
    return _Kind(base, optional)


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "string"
    if isinstance(value, dict):
        return "table"
    if isinstance(value, list):
        return "array"
    return type(value).__name__


_ALLOWED = {
    "int": "an integer",
    "float": "a number",
    "str": "a string",
    "bool": "true or false",
    "mapping": "a table of parameters",
    "list": "an array",
}


def _convert(kind: _Kind, value: Any) -> Any:
    """The value as the field's type, or raise ``TypeError`` saying what is allowed."""
    b = kind.base
    ok = {
        "int": isinstance(value, int) and not isinstance(value, bool),
        "float": isinstance(value, int | float) and not isinstance(value, bool),
        "str": isinstance(value, str),
        "bool": isinstance(value, bool),
        "mapping": isinstance(value, dict),
        "list": isinstance(value, list),
        "any": True,
    }[b]
    if not ok:
        raise TypeError(f"must be {_ALLOWED[b]}, not {_type_name(value)}")
    if b == "float":
        return float(value)
    if b == "list":
        return tuple(value)
    return value


# --- where a key is in the text ----------------------------------------------

_HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$")


def _line_of(text: str, key: str, table: str | None = None) -> int | None:
    """Best-effort 1-based line of ``key`` (in ``[table]``, or top level / dotted)."""
    current: str | None = None
    pattern = re.compile(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*[=.]")
    dotted = re.compile(rf"^\s*{re.escape(table)}\s*\.\s*{re.escape(key)}\s*=") if table else None
    header_line = None
    for n, line in enumerate(text.splitlines(), start=1):
        m = _HEADER.match(line)
        if m:
            current = m.group(1).strip().strip("\"'")
            if table is None and current == key:
                return n
            if current == table:
                header_line = n
            continue
        if current == table and pattern.match(line):
            return n
        if current is None and dotted is not None and dotted.match(line):
            return n
    return header_line


# --- reading ------------------------------------------------------------------


def fields() -> dict[str, attrs.Attribute]:  # type: ignore[type-arg]
    """The scene-file keys: ``Scene``'s attrs fields by name, in declaration order.

    Returns
    -------
    dict of str to attrs.Attribute
        Field name -> field.
    """
    return {f.name: f for f in attrs.fields(Scene)}


def scene_from_dict(data: Mapping[str, Any], *, text: str = "", source: str = "") -> Scene:
    """A scene from a parsed TOML document.

    Parameters
    ----------
    data : Mapping of str to Any
        The parsed document.
    text : str, optional
        The document's text, only used to find line numbers for errors.
    source : str, optional
        The file name, for errors.

    Returns
    -------
    Scene
        The scene.

    Raises
    ------
    SceneFileError
        An unknown key or a value the scene rejects, naming the key and its line.
    """
    known = fields()
    err = lambda msg, key=None, table=None: SceneFileError(  # noqa: E731
        msg, key=key, line=_line_of(text, key.split(".")[-1], table) if key else None, source=source
    )
    for key in data:
        if key not in known:
            raise err(
                f"unknown key {key!r}: a scene file's keys are the scene's fields: {', '.join(known)}",
                key,
            )
    missing = [n for n, f in known.items() if f.default is attrs.NOTHING and n not in data]
    if missing:
        raise SceneFileError(
            f"missing required key{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))}",
            key=missing[0],
            source=source,
        )
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        kind = _kind(known[key])
        try:
            kwargs[key] = _convert(kind, value)
        except TypeError as exc:
            raise err(f"{key}={value!r} is not allowed: {key} {exc}", key) from None
        if kind.base == "mapping":
            for sub, v in value.items():
                if isinstance(v, dict):
                    raise err(f"{key}.{sub}: nested tables are not allowed in {key}", f"{key}.{sub}", key)
    try:
        return Scene(**kwargs)
    except (ValueError, TypeError) as exc:
        raise _located(str(exc), kwargs, text, source) from None


def _located(message: str, keys: Iterable[str], text: str, source: str) -> SceneFileError:
    """``message`` as an error naming the first of ``keys`` it mentions, and that key's line in ``text``."""
    named = [k for k in keys if re.search(rf"\b{re.escape(k)}\b", message)]
    # The key the message starts with, else the first one it mentions.
    culprit = next((k for k in named if message.startswith(k)), named[0] if named else None)
    if culprit is None:
        message = f"scene: {message}"
    elif not message.startswith(culprit):
        message = f"{culprit}: {message}"
    sub = re.search(rf"\b{re.escape(culprit)}(?:\.|\[[\"']?)([A-Za-z0-9_-]+)", message) if culprit else None
    line_key, table = (sub.group(1), culprit) if sub else (culprit, None)
    return SceneFileError(
        message, key=culprit, line=_line_of(text, line_key, table) if line_key else None, source=source
    )


def locate(error: ValueError, path: str | Path) -> ValueError:
    """An error raised by a scene read from ``path`` as a :class:`SceneFileError`.

    The error (a component rejecting its parameters, say) then names the
    file, the key and its line.

    For errors found after the file was read, when the components are built:
    ``q_params={'nope': 1} is not allowed: ...`` becomes
    ``pile.toml:7: q_params={'nope': 1} is not allowed: ...``, the line of
    ``q_params`` (its ``[q_params]`` header, or its key). The field is the
    one the error was raised for (its ``scene_field``, set where the
    components are built), else the scene field the message starts with;
    the rest of the message is never searched, so an error about something
    else (a damaged checkpoint, say) is returned as it is.

    Parameters
    ----------
    error : ValueError
        The error.
    path : str or Path
        The scene file.

    Returns
    -------
    ValueError
        A :class:`SceneFileError`, or ``error`` itself.
    """
    if isinstance(error, SceneFileError):
        return error
    message = str(error)
    field = getattr(error, "scene_field", None)
    if field is None:
        lead = re.match(r"[A-Za-z_][A-Za-z0-9_]*", message)
        field = lead.group(0) if lead else None
    if field not in fields():
        return error
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        text = ""
    sub = re.match(rf"{re.escape(field)}(?:\.|\[[\"']?)([A-Za-z0-9_-]+)", message)
    line_key, table = (sub.group(1), field) if sub else (field, None)
    if not re.match(rf"{re.escape(field)}\b", message):
        message = f"{field}: {message}"
    return SceneFileError(message, key=field, line=_line_of(text, line_key, table), source=str(path))


def scene_from_toml(text: str, *, source: str = "") -> Scene:
    """Parse scene-file text.

    Parameters
    ----------
    text : str
        The scene file's text (TOML).
    source : str, default ""
        A file name for the messages.

    Returns
    -------
    Scene
        The scene it describes, validated.

    Raises
    ------
    SceneFileError
        Text that is not TOML, or a key or value that is not allowed (the
        message names ``source``, the key and its line).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line = None
        m = re.search(r"line (\d+)", str(exc))
        if m:
            line = int(m.group(1))
        raise SceneFileError(f"not valid TOML: {exc}", line=line, source=source) from None
    return scene_from_dict(data, text=text, source=source)


def load_scene(path: str | Path) -> Scene:
    """Read a scene file (TOML).

    Parameters
    ----------
    path : str or path-like
        The scene file (UTF-8 TOML, docs/scenes.md).

    Returns
    -------
    Scene
        The scene it describes, validated.

    Raises
    ------
    SceneFileError
        An unreadable file, or a key or value that is not allowed (the
        message names the file, the key and, where known, its line).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SceneFileError(f"cannot read the scene file: {exc.strerror}", source=str(path)) from None
    except UnicodeDecodeError as exc:
        raise SceneFileError(
            f"not a scene file: not UTF-8 text (byte {exc.start} is {exc.object[exc.start]:#04x})",
            source=str(path),
        ) from None
    return scene_from_toml(text, source=str(path))


# --- writing ------------------------------------------------------------------


def _key(name: str) -> str:
    return name if _BARE_KEY.match(name) else _string(name)


def _string(value: str) -> str:
    out = ['"']
    for ch in value:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def toml_value(value: Any) -> str:
    """One TOML value for the simple types a scene holds (bool, int, float, str, arrays, flat tables).

    Parameters
    ----------
    value : Any
        The value.

    Returns
    -------
    str
        Its TOML text.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_key(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} ({type(value).__name__}) as TOML")


#: Scene fields that name a component (or hold one, in a scene built in Python).
COMPONENT_FIELDS = ("lattice", "transfer", "q_distribution", "crack", "loading")


def _naming_hint(field: str, component: Any) -> str:
    """How to name a component object in a scene file: its registered name, where its class has one."""
    from granular_crack.registry import get_registry

    name = getattr(type(component), "name", None)
    try:
        registered = isinstance(name, str) and get_registry().get(field, name) is type(component)
    except Exception:  # only a hint: a registry that fails to load (a broken plugin) gives none
        registered = False
    if registered:
        params = getattr(type(component), "params_field", f"{field}_params")
        return f"give its registered name, {field}={name!r}, and its parameters in {params}"
    return "register the class (a granular_crack.hookimpl, docs/plugins.md) and give its name"


def scene_to_toml(scene: Scene, *, header: str | None = None) -> str:
    """The scene as scene-file text; ``scene_from_toml(scene_to_toml(s)) == s``.

    Every field is written (defaults included) so that the text alone
    reproduces the run; ``None`` fields are left out (TOML has no null) and
    mapping fields become tables at the end.

    Parameters
    ----------
    scene : Scene
        The scene; its components must be names, not objects.
    header : str or None, default None
        Text written first as TOML comments, one ``#`` line per line.

    Returns
    -------
    str
        The scene file's text.

    Raises
    ------
    ValueError
        A component given as an object, which a scene file cannot name.
    """
    lines: list[str] = []
    if header:
        lines += [f"# {h}" if h else "#" for h in header.splitlines()]
    tables: list[tuple[str, Mapping[str, Any]]] = []
    for f in attrs.fields(Scene):
        value = getattr(scene, f.name)
        if value is None:
            continue
        if isinstance(value, Mapping):
            tables.append((f.name, value))
            continue
        if f.name in COMPONENT_FIELDS and not isinstance(value, str):
            raise ValueError(
                f"{f.name}={value!r} is a component object, and a scene file names its components: "
                + _naming_hint(f.name, value)
            )
        lines.append(f"{_key(f.name)} = {toml_value(value)}")
    for name, table in tables:
        # TOML has no null: a parameter set to None is left out (the component's default).
        items = [(k, v) for k, v in table.items() if v is not None]
        if not items:
            continue
        lines.append("")
        lines.append(f"[{_key(name)}]")
        lines += [f"{_key(str(k))} = {toml_value(v)}" for k, v in items]
    return "\n".join(lines) + "\n"


def write_scene(scene: Scene, path: str | Path) -> None:
    """Write the scene as a scene file, atomically (temporary file, then rename).

    Parameters
    ----------
    scene : Scene
        The scene; its components must be names, not objects.
    path : str or path-like
        The scene file to write (:func:`load_scene` reads it back the same).

    Raises
    ------
    ValueError
        A component given as an object, which a scene file cannot name.
    """
    from granular_crack.io import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(scene_to_toml(scene), encoding="utf-8")
