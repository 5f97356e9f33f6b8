"""Command-line entry point. Each command lives in its own ``<name>_cmd.py`` module, a thin wrapper
over a library function; every such module is imported here so that it registers itself."""

from __future__ import annotations

import importlib
import pkgutil

from ikmr_cli.cli.app import app

for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__) if m.name.endswith("_cmd")):
    importlib.import_module(f"{__name__}.{_mod}")


def main() -> None:
    app()
