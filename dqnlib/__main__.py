"""``python -m dqnlib`` runs the command line."""

import sys

from dqnlib.cli import main

sys.exit(main())
