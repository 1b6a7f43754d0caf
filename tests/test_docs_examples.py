"""The code on the documentation's pages runs: every ```python block of the home page, getting
started and the tutorials, in page order in one namespace per page (in a temporary folder, since the
examples write PNGs). Blocks that start with ``# needs FITMATCH_DATA`` read third-party data and are
left to the real-data tests of the same calls."""

import re
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

DOCS = Path(__file__).resolve().parents[1] / "docs"
PAGES = [DOCS / "index.md", DOCS / "getting-started.md", *sorted((DOCS / "tutorials").glob("*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks(page: Path) -> list[str]:
    return [b for b in BLOCK.findall(page.read_text()) if not b.startswith("# needs FITMATCH_DATA")]


def test_every_tutorial_has_code():
    assert {p.stem for p in PAGES} >= {"robust-homography", "multi-model", "joint-matching", "sfm", "batch"}
    assert all(blocks(p) for p in PAGES)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.stem)
def test_page_code_runs(page, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"docs_{page.stem}"}
    for i, code in enumerate(blocks(page)):
        exec(compile(code, f"{page.name}[block {i}]", "exec"), namespace)
    plt.close("all")
    written = [p.name for p in tmp_path.rglob("*.png")]
    if "plot" in page.read_text() and page.parent.name == "tutorials":
        assert written, f"{page.name}: its figure code wrote no PNG"
