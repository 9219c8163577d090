"""``python -m puma_cosim.cli``: the command line."""
from puma_cosim.cli.main import console

console()
