"""`pierlio decode DEVICE ...`: turn a device's recorded bytes into a table of measurements.

Each device's command lives in its own module and registers itself on ``decode_app``; the imports at the
bottom pull them in.
"""

from __future__ import annotations

import typer

decode_app = typer.Typer(help="Decode a device's recorded bytes into measurements.", no_args_is_help=True)

# Device commands register themselves on import (one module per device).
# -- device commands: begin --
from pierlio.app import decode_mip, decode_ubx, decode_vlp16  # noqa: E402, F401
# -- device commands: end --
