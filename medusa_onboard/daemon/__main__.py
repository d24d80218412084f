"""``python -m medusa_onboard.daemon``: the same as the ``medusa-onboard`` console script."""

import sys

from medusa_onboard.daemon.cli import main

sys.exit(main())
