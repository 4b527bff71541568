"""benchmarks/RESULTS.md: its rendered tables match their data files, and its size stays readable."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).parents[1]


def _tables():
    spec = importlib.util.spec_from_file_location("tables", ROOT / "benchmarks" / "tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_rendered_table_matches_its_data_file():
    tables = _tables()
    for doc in tables.DOCUMENTS:
        assert tables.render(doc.read_text())[1] == [], f"stale tables in {doc}: run python benchmarks/tables.py"
    placed = [m.group(2) for m in tables.BLOCK.finditer(tables.RESULTS.read_text())]
    assert sorted(placed) == sorted(tables.TABLES)  # RESULTS.md shows each table once


def test_a_stale_table_is_found():
    tables = _tables()
    text = tables.RESULTS.read_text()
    stale = text.replace("<!-- table carry -->\n", "<!-- table carry -->\nan edited line\n", 1)
    assert tables.render(stale)[1] == ["carry"]


def test_results_is_a_summary_then_sections_within_800_lines():
    lines = (ROOT / "benchmarks" / "RESULTS.md").read_text().split("\n")
    assert len(lines) <= 800
    first = next(i for i, line in enumerate(lines) if line.startswith("## 1."))
    summary = next(i for i, line in enumerate(lines) if line == "## Summary")
    assert first - summary <= 60
