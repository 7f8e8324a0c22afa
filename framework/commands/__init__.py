"""Core sub-commands contributed through ``covplan_add_commands``, like any plugin's.

Every module in this package that defines a ``command`` (a ``click.Command``) is added to the CLI.
"""

from __future__ import annotations

import importlib
import pkgutil

from covplan import hookimpl


@hookimpl
def covplan_add_commands(cli):
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        command = getattr(module, "command", None)
        if command is not None:
            cli.add_command(command)
