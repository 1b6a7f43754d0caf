"""The code on the documentation's pages runs: every ```python block of the home page, getting
started, the tutorials and the guides, in page order in one namespace per page (in a temporary
folder, since the examples write PNGs). Blocks that start with ``# needs FITMATCH_DATA`` read third-party data and are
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


# --------------------------------------------------------------------------- the guides
# The guides' blocks are fragments about a user's own data (src, dst, img1, f1, i, j, ...): they run
# here in page order on stand-ins of those inputs (generated, small), so that every name, argument
# and attribute they show exists and works.
GUIDES = [*sorted((DOCS / "guide").glob("*.md")), DOCS / "architecture.md"]


@pytest.fixture(scope="module")
def stand_ins():
    import cv2
    import numpy as np

    import fitmatch
    from fitmatch.datasets.synthetic import planted_motions
    from fitmatch.features import match_ratio

    rng = np.random.default_rng(0)
    img1 = cv2.resize((rng.random((25, 35)) * 255).astype(np.uint8), (280, 200), interpolation=cv2.INTER_CUBIC)
    img2 = img1.copy()   # two halves moving differently
    img2[:, :140] = np.roll(img1, 6, axis=1)[:, :140]
    img2[:, 140:] = np.roll(img1, 9, axis=0)[:, 140:]
    src, dst, _, _ = planted_motions(seed=0, n_motions=2, per_motion=40, n_outliers=10)
    f1, f2 = fitmatch.detect(img1), fitmatch.detect(img2)
    m = match_ratio(f1, f2, 0.8)
    cameras = np.stack([np.c_[np.eye(3), [0.0, 0.0, 5.0]], np.c_[np.eye(3), [-1.0, 0.0, 5.0]]])
    X = np.array([0.2, 0.1, 1.0, 1.0])
    obs = [[c, *((P @ X)[:2] / (P @ X)[2])] for c, P in enumerate(cameras)]
    return dict(img1=img1, img2=img2, gray1=img1, src=src, dst=dst, f1=f1, f2=f2, i=m[:, 0], j=m[:, 1],
                obs=obs, cameras=cameras)


@pytest.mark.parametrize("page", GUIDES, ids=lambda p: p.stem)
def test_guide_code_runs(page, stand_ins, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.chdir(tmp_path)
    from fitmatch.errors import DataNotFoundError

    namespace = {"__name__": f"docs_{page.stem}", **stand_ins}
    for i, code in enumerate(blocks(page)):
        try:
            exec(compile(code, f"{page.name}[block {i}]", "exec"), namespace)
        except DataNotFoundError as exc:   # a data-set name (adelaide:..., cmp:...) without FITMATCH_DATA
            pytest.skip(f"{page.name} block {i}: {exc}")
    plt.close("all")
