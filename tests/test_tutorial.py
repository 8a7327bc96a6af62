"""docs/tutorial.ipynb runs from top to bottom and shows what it promises."""

from __future__ import annotations

import base64
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
pytest.importorskip("pandas")
pytest.importorskip("xarray")

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "tutorial.ipynb"


def outputs(cell: dict) -> dict[str, list]:
    """Each mime type of a code cell's outputs, with its data."""
    found: dict[str, list] = {}
    for out in cell.get("outputs", []):
        if out.get("output_type") == "error":
            raise AssertionError("".join(out.get("traceback", [])))
        for mime, data in out.get("data", {}).items():
            found.setdefault(mime, []).append(data)
        if out.get("output_type") == "stream":
            found.setdefault(out["name"], []).append(out["text"])
    return found


def test_the_tutorial_runs_and_shows_its_objects(tmp_path: Path) -> None:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    by_source = {c.source.splitlines()[-1]: outputs(c) for c in code}
    # The scene and the result as HTML, the result with its crack map.
    assert "<strong>Scene</strong>" in by_source["scene"]["text/html"][0]
    result_html = by_source["result"]["text/html"][0]
    assert "<strong>Result</strong>" in result_html and "data:image/png;base64," in result_html
    # The progress bar: a widget where ipywidgets is installed, text otherwise.
    try:
        import ipywidgets  # noqa: F401

        assert "application/vnd.jupyter.widget-view+json" in by_source["result"]
    except ImportError:
        assert "stderr" in by_source["result"]
    # A DataFrame and a Dataset as HTML tables.
    assert "<table" in by_source["df.head()"]["text/html"][0]
    assert "xarray.Dataset" in by_source["ds"]["text/html"][0]
    # The xarray plot, a PNG.
    assert base64.b64decode(by_source["plt.show()"]["image/png"][0])[:4] == b"\x89PNG"
    # The animation: a GIF of 12 frames, written where the notebook ran.
    gif = by_source["Image(filename=path)"]["image/gif"][0]
    assert base64.b64decode(gif)[:6] == b"GIF89a"
    from PIL import Image

    assert Image.open(tmp_path / "tutorial-run.gif").n_frames == 12
