"""``python -m puma_cosim.cli``: the command line."""
import sys

from puma_cosim.cli.main import main

sys.exit(main())
