"""``puma-cosim``, the command line (docs/user-guide.md)."""
from cosim.cli.common import EXIT_USAGE
from cosim.cli.main import main, make_parser

__all__ = ["EXIT_USAGE", "main", "make_parser"]
