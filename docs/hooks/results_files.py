"""mkdocs hook: pages may show the committed benchmark figures (``benchmarks/results/*.png``, outside
``docs/``) by their repository path; the referenced files are served under ``results-files/`` and the
links rewritten, so that the links are checked like any other (``--strict``)."""

import os
import re
from pathlib import Path

from mkdocs.structure.files import File

_LINK = re.compile(r"\]\(((?:\.\./)+benchmarks/results/([\w.\-]+))\)")
PREFIX = "results-files"


def _results_dir(config) -> Path:
    return Path(config["docs_dir"]).resolve().parent / "benchmarks" / "results"


def on_files(files, config):
    docs = Path(config["docs_dir"])
    names = set()
    for f in files.documentation_pages():
        names.update(m.group(2) for m in _LINK.finditer((docs / f.src_uri).read_text(encoding="utf-8")))
    for name in sorted(names):
        path = _results_dir(config) / name
        if path.is_file():
            files.append(File.generated(config, f"{PREFIX}/{name}", abs_src_path=str(path)))
    return files


def on_page_markdown(markdown, page, config, files):
    page_dir = os.path.dirname(page.file.src_uri)
    results = _results_dir(config)
    docs = Path(config["docs_dir"]).resolve()

    def fix(m):
        target = (docs / page_dir / m.group(1)).resolve()
        if target.parent != results:
            return m.group(0)
        return "](" + os.path.relpath(f"{PREFIX}/{m.group(2)}", page_dir or ".").replace(os.sep, "/") + ")"

    return _LINK.sub(fix, markdown)
