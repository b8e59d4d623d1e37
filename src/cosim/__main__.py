"""``python -m cosim`` and the ``cosim`` command: see :mod:`cosim.cli.program`."""

import os
import sys


def main() -> None:
    """Load the command line and run it; a Ctrl-C while it loads ends without a traceback."""
    try:
        from cosim.cli.program import exit_with
    except KeyboardInterrupt:
        sys.stderr.write("cosim: interrupted\n")
        sys.stderr.flush()
        os._exit(130)
    exit_with()


if __name__ == "__main__":
    main()
