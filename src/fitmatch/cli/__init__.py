"""The ``fitmatch`` command line: a thin layer over the public API.

Each top-level command lives in its own module of this package and is imported only
when it runs (so ``fitmatch --help`` stays fast). A command whose module does not
exist yet is simply not listed. Every command follows the convention of
:mod:`fitmatch.cli.common` (``--out``, ``--plot``, ``--quiet``, ``--seed``; one ``Error:``
line and exit code 2 for a bad input).
"""

from __future__ import annotations

import importlib
import importlib.util

import click

from fitmatch.cli.common import FitmatchGroup

# command name -> (module, attribute)
COMMANDS = {
    "demo": ("fitmatch.cli.demo", "demo"),
    "kslack": ("fitmatch.cli.kslack", "kslack"),
    "homography": ("fitmatch.cli.homography", "homography"),
    "fit": ("fitmatch.cli.fit", "fit"),
    "match": ("fitmatch.cli.match", "match"),
    "bench": ("fitmatch.cli.bench", "bench"),
    "report": ("fitmatch.cli.report", "report"),
    "schema": ("fitmatch.cli.schema", "schema"),
}


class LazyGroup(FitmatchGroup):
    def list_commands(self, ctx):
        return sorted(name for name, (mod, _) in COMMANDS.items() if importlib.util.find_spec(mod) is not None)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        mod, attr = COMMANDS[name]
        if importlib.util.find_spec(mod) is None:
            return None
        return getattr(importlib.import_module(mod), attr)


@click.group(cls=LazyGroup)
@click.version_option(package_name="fitmatch")
def main():
    """fitmatch: robust geometric model fitting (K-slack) and joint fitting & matching (EFM)."""


if __name__ == "__main__":  # pragma: no cover
    main()
