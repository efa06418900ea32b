"""``python -m lab``: the same CLI as ``depthpilot-ground`` (lab commands included)."""

import sys

from ground.cli import main

sys.exit(main())
