"""``python -m davinci_fluids`` is the ``davinci`` command."""

import sys

from davinci_fluids.cli import main

sys.exit(main())
