"""``python -m orchestrator`` is the same as ``mgcosim``."""

import sys

from orchestrator.cli import main

sys.exit(main())
