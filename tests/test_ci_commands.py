"""CI (.ci/run) runs the README's test and documentation commands, found by their markers."""

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _extract(marker: str) -> str:
    script = (ROOT / ".ci" / "run").read_text()
    start = script.index("extract() {")
    func = script[start:script.index("\n}\n", start) + 3]
    out = subprocess.run(["bash", "-c", f"{func}\nextract {marker}"], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    return out.stdout.strip()


def test_readme_commands_found_by_ci():
    test_cmd, docs_cmd = _extract("test-command"), _extract("docs-command")
    assert 'pip install -e ".[test]"' in test_cmd and "pytest" in test_cmd
    assert 'pip install -e ".[docs]"' in docs_cmd and docs_cmd.endswith("mkdocs build --strict")
    assert _extract("no-such-marker") == ""


def test_docs_extra_declares_the_builder():
    text = (ROOT / "pyproject.toml").read_text()
    docs = next(line for line in text.splitlines() if line.startswith("docs = "))
    assert all(pkg in docs for pkg in ("mkdocs", "mkdocs-material", "mkdocstrings[python]"))
