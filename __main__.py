"""``python -m singletrack`` runs the command-line interface."""

import sys

from singletrack.cli import main

sys.exit(main())
