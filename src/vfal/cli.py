"""The ``vfal`` command line. Each subcommand maps to something a user does.

Examples:
    vfal scenarios
    vfal sim probe --scenario fixed --json
"""

from __future__ import annotations

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
