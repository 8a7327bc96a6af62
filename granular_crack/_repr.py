"""Short text and HTML representations of scenes, results and components (notebooks show the HTML)."""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Iterable
from typing import Any

import attrs
import numpy as np


def changed_fields(instance: Any, always: Iterable[str] = ()) -> dict[str, Any]:
    """The attrs fields of ``instance`` named in ``always`` or that differ from their default."""
    keep = set(always)
    out: dict[str, Any] = {}
    for field in attrs.fields(type(instance)):
        value = getattr(instance, field.name)
        default = field.default
        if isinstance(default, attrs.Factory):  # type: ignore[arg-type]
            default = default.factory()  # type: ignore[attr-defined]
        elif default is attrs.NOTHING:
            keep.add(field.name)
        if field.name in keep or value != default:
            out[field.name] = value
    return out


def call_repr(name: str, values: dict[str, Any]) -> str:
    """``Name(a=1, b='x')``."""
    return f"{name}({', '.join(f'{k}={v!r}' for k, v in values.items())})"


def table(rows: Iterable[tuple[str, Any]]) -> str:
    """A two-column HTML table of names and values (escaped)."""
    cells = "".join(
        f"<tr><th style='text-align:left;padding-right:1em'>{html.escape(str(k))}</th>"
        f"<td style='text-align:left'><code>{html.escape(v if isinstance(v, str) else repr(v))}</code>"
        "</td></tr>"
        for k, v in rows
    )
    return f"<table>{cells}</table>"


def block(title: str, body: str, details: str = "") -> str:
    """A titled block; ``details`` goes into a collapsed ``<details>`` under it."""
    more = f"<details><summary>more</summary>{details}</details>" if details else ""
    return f"<div><strong>{html.escape(title)}</strong>{body}{more}</div>"


def png_image(image: np.ndarray, *, cmap: str, vmin: float, vmax: float, max_pixels: int = 400) -> str:
    """An ``<img>`` of a 2-D array (nearest-neighbour scaled to at most ``max_pixels`` wide), PNG inline."""
    from matplotlib import image as mpimg

    h, w = image.shape
    step = max(1, int(np.ceil(max(h, w) / max_pixels)))
    small = image[::step, ::step]
    buffer = io.BytesIO()
    mpimg.imsave(buffer, small, cmap=cmap, vmin=vmin, vmax=vmax, format="png")
    width = min(max_pixels, max(small.shape[1], 1) * max(1, max_pixels // max(small.shape[1], 1)))
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return (
        f"<img src='data:image/png;base64,{data}' width='{width}' "
        "style='image-rendering:pixelated' alt='crack map'/>"
    )
