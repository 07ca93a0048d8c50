"""``python -m vodrnn`` runs the command line."""

import sys

from vodrnn.cli import main

sys.exit(main())
