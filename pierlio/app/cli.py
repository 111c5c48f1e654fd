"""The `pierlio` command: a thin mapping of arguments onto the library; errors are caught once, here."""

from __future__ import annotations

import sys

import typer
from rich.console import Console

from pierlio.app.bench_cmd import bench_app
from pierlio.app.decode import decode_app
from pierlio.app.demo_cmd import demo
from pierlio.app.inspect_cmd import inspect
from pierlio.app.live_cmd import live
from pierlio.app.replay_cmd import replay
from pierlio.app.run_cmd import run
from pierlio.app.run_cmds import decay, table2
from pierlio.app.simulate_cmd import simulate
from pierlio.core.errors import PierlioError

app = typer.Typer(
    name="pierlio",
    help="LiDAR-inertial localization and i-Boat2 navigation for small USVs under port piers.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
app.add_typer(decode_app, name="decode")
app.add_typer(bench_app, name="bench")
app.command()(demo)
app.command()(table2)
app.command()(decay)
app.command()(simulate)
app.command()(inspect)
app.command()(replay)
app.command()(run)
app.command()(live)

err_console = Console(stderr=True)


def main() -> None:
    """Console-script entry: run the CLI, turning any PierlioError into one line on stderr and exit 1."""
    try:
        app()
    except PierlioError as err:
        err_console.print(f"[bold red]error:[/] {err}", highlight=False, soft_wrap=True)
        sys.exit(1)
