"""``python -m lidarfeat``: the command line, as the ``lidarfeat`` script runs it."""

import sys

from .cli import main

sys.exit(main())
