"""``python -m teleop``."""

import sys

from teleop.app import main

sys.exit(main())
