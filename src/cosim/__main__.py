"""``python -m cosim``: see :mod:`cosim.cli`."""

import os
import sys

try:  # Ctrl-C while the modules load (before the CLI handles signals): no traceback
    from cosim.cli import exit_with
except KeyboardInterrupt:
    sys.stderr.write("cosim: interrupted\n")
    os._exit(130)

exit_with()
