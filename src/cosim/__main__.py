"""``python -m cosim``: see :mod:`cosim.cli`."""

from cosim.cli import exit_with

exit_with()
