"""``python -m fgs_nodes.cli``."""
import sys

from . import main

sys.exit(main())
