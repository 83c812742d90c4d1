"""``python -m sca_gym.cli``."""

import sys

from . import main

sys.exit(main())
