"""``puma-cosim``, the command line: one module per command group (docs/user-guide.md)."""
from cosim.cli.main import EXIT_USAGE, main, make_parser

__all__ = ["EXIT_USAGE", "main", "make_parser"]
