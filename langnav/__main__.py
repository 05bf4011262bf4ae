"""``python -m langnav`` runs the CLI."""

import sys

from langnav.cli.main import main

sys.exit(main())
