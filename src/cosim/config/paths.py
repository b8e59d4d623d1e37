"""Where the engine finds named scenarios and built FMUs, and writes results.

* Named scenarios: the folders of ``COSIM_SCENARIO_DIR`` (one or more, separated by
  ``os.pathsep``), then the folders plugins register (the paper study's ``scenarios/``,
  handed over in a :class:`~cosim.config.catalog.Catalog`); the first folder holding
  ``NAME.toml`` wins.
* Built FMUs: ``COSIM_FMU_DIR``, else ``build/fmus`` of the source checkout the engine runs
  from, else ``build/fmus`` in the working folder (an installed package); the FMU build
  (``python -m cosim build``, ``python build.py``) writes where this says.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from cosim.base.errors import InputError

#: The source checkout this package runs from, if it does (``src/cosim`` in it).
CHECKOUT = Path(__file__).resolve().parents[3]


def scenario_dirs(registered: Iterable[Path] = ()) -> list[Path]:
    """The folders searched for named scenarios, in order: ``COSIM_SCENARIO_DIR``'s, then
    ``registered`` (the plugins')."""
    listed = os.environ.get("COSIM_SCENARIO_DIR", "")
    mine = [Path(p) for p in listed.split(os.pathsep) if p]
    return [*mine, *registered]


def fmu_dir() -> Path:
    """Folder of the built FMUs (see the module's docstring)."""
    if "COSIM_FMU_DIR" in os.environ:
        return Path(os.environ["COSIM_FMU_DIR"])
    if (CHECKOUT / "build.py").is_file() and (CHECKOUT / "src" / "cosim").is_dir():
        return CHECKOUT / "build" / "fmus"
    return Path("build") / "fmus"


@contextlib.contextmanager
def fmu_dir_of(folder: Path | None) -> Iterator[None]:
    """Within: the built FMUs are those of ``folder`` (``--fmu-dir``), for this process and
    the workers it starts (as ``COSIM_FMU_DIR``); None changes nothing. A folder that is not
    there is an :class:`~cosim.base.errors.InputError`."""
    if folder is None:
        yield
        return
    if not folder.is_dir():
        raise InputError(f"--fmu-dir {folder}: no such folder")
    with environment("COSIM_FMU_DIR", str(folder.resolve())):
        yield


@contextlib.contextmanager
def environment(variable: str, value: str) -> Iterator[None]:
    """Within: the environment variable ``variable`` is ``value`` (for this process, the
    native code in it and the processes it starts); after, what it was."""
    before = os.environ.get(variable)
    os.environ[variable] = value
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(variable, None)
        else:
            os.environ[variable] = before


def results_dir() -> Path:
    """Default folder of result files: ``results/`` in the working directory."""
    return Path("results")
