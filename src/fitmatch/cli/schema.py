"""``fitmatch schema [TYPE]``: the JSON Schema of a result type (the ``"result"`` of a command's JSON)."""

from __future__ import annotations

import click

from fitmatch.cli.common import check_outputs, fail, out_option, quiet_option, write_json

COMMAND_RESULTS = {"kslack homography": "KSlackResult", "kslack line": "KSlackResult", "kslack sfm": "SfMRun",
                   "homography": "RobustHomographyInfo", "fit homographies": "PearlResult", "match": "EFMResult"}


def _load_result_types() -> list[str]:
    """Import every public entry point (and the SfM path) so that their result classes are registered."""
    import fitmatch
    import fitmatch.algorithms.sfm  # noqa: F401  (kslack_sfm's SfMRun)
    from fitmatch.results import registered_types

    for name in fitmatch.__all__:
        getattr(fitmatch, name)
    return registered_types()


@click.command("schema")
@click.argument("type_name", metavar="[TYPE]", required=False)
@out_option
@quiet_option
def schema(type_name, out, quiet):
    """Print the JSON Schema of result TYPE (e.g. KSlackResult), or list the types and the commands using them."""
    from fitmatch.results import json_schema, result_class

    types = _load_result_types()
    check_outputs(out)
    if type_name is None:
        if out is not None:
            fail("--out: the list of types is printed, not written; give a TYPE to write its schema")
        users = {}
        for cmd, t in COMMAND_RESULTS.items():
            users.setdefault(t, []).append(cmd)
        for t in types:
            click.echo(f"{t:22s} {', '.join(users.get(t, []))}".rstrip())
        return
    if type_name not in types:
        fail(f"TYPE {type_name!r}: must be one of {types}")
    write_json(json_schema(result_class(type_name)), out, quiet)
