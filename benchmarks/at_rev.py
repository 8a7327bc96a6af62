"""One module of the package as it is at another commit, imported beside this checkout's.

For the benchmarks that time old and new code alternated in one process
(``kernel_ab.py``, ``recorded_writes.py --rev``): this machine's speed swings
too much between processes for two runs to compare checkouts.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent


def module_at(rev: str, path: str, folder: Path) -> ModuleType:
    """The file ``path`` (relative to the repository) at commit ``rev``, imported from ``folder``.

    Its module is named after the file with ``_at_rev`` appended and registered in
    ``sys.modules``, as an import does (attrs and numba's cache look it up). Exits
    with a message naming ``--rev`` where git cannot give the file.
    """
    shown = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True, text=True,
                           check=False)  # fmt: skip
    if shown.returncode != 0:
        sys.exit(f"--rev {rev!r}: git show cannot give {path}: {shown.stderr.strip()}")
    name = Path(path).stem + "_at_rev"
    copy = folder / f"{name}.py"  # numba caches a copy's compiled kernels beside it
    copy.write_text(shown.stdout)
    spec = importlib.util.spec_from_file_location(name, copy)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
