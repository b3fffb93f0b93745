"""``python -m optarm`` runs the command line."""

import sys

from optarm.cli import main

if __name__ == "__main__":
    sys.exit(main())
