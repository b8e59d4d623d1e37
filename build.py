"""Build the FMUs into ``build/fmus`` (``--help`` for the options): the checkout's entry to
:mod:`auv_study.fmu_build`, which ``python -m cosim build`` runs too."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "src"))  # runs before an install

from auv_study.fmu_build import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
