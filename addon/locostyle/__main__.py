"""``python3 -m locostyle``: the command line (see locostyle.cli)."""
import sys

from .cli import main

sys.exit(main())
