"""The FMI version this copy of the kit runs as: 2 (pythonfmu) in the source tree.

``build.py --fmi-version 3`` rewrites this one line in the copy it bundles into an FMI 3.0
FMU, so the same wrapper scripts and ``Var`` rows build both targets.
"""

FMI_VERSION = 2
