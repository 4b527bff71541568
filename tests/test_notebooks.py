"""Every notebook runs top to bottom (at small sizes: its first line ``QUICK = False`` set True):
nbclient raises on the first cell that fails, and every code cell must have run, in order. Each
imports cfjax alone, beside numpy and matplotlib: the public API is enough."""

import re
from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))
QUICK = "QUICK = False"


def test_there_are_notebooks():
    assert [p.stem[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04", "05", "06"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_a_notebook_imports_cfjax_alone(path):
    nb = nbformat.read(path, as_version=4)
    lines = [line.strip() for c in nb.cells if c.cell_type == "code" for line in c.source.splitlines()]
    imports = [line for line in lines if re.match(r"(import|from) ", line)]
    allowed = {"import cfjax", "import numpy as np", "import matplotlib.pyplot as plt"}
    assert imports and set(imports) <= allowed, sorted(set(imports) - allowed)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    assert first.source.startswith(QUICK)
    first.source = first.source.replace(QUICK, "QUICK = True", 1)
    nbclient.NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
