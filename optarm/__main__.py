"""``python -m optarm`` runs the command line."""

import sys

from optarm.cli import main

sys.exit(main())
