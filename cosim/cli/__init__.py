"""``puma-cosim``, the command line (docs/user-guide.md)."""
from puma_cosim.cli.common import EXIT_USAGE
from puma_cosim.cli.main import main, make_parser

__all__ = ["EXIT_USAGE", "main", "make_parser"]
