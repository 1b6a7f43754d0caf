"""mkdocs hook: Sphinx cross-reference roles in the docstrings (``:func:`x```, ``:class:`~a.b.C```)
are shown as the plain code name, as Sphinx shows them, not with the role spelled out."""

import re

_ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|attr|data|obj|exc|const):<code>(~?)([^<]*)</code>")


def _name(match: re.Match) -> str:
    tilde, target = match.groups()
    return f"<code>{target.rsplit('.', 1)[-1] if tilde else target}</code>"


def on_page_content(html, page, config, files):
    return _ROLE.sub(_name, html)
