"""``python -m hybrid.cli`` (the same as ``python -m hybrid`` and the ``hybrid`` script)."""
import sys

from hybrid.cli import main

sys.exit(main())
