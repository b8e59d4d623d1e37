"""auv-cosim's generic FMI 2.0 and 3.0 co-simulation master and command line.

The engine's layers, each a folder that imports only the ones below it (import-linter's
layers contract in pyproject.toml): ``cli`` > ``campaigns`` > ``tools`` | ``interop`` >
``api`` > ``run`` (the step loop) > ``fmi`` > ``config`` > ``base``.

The names below load on first use (PEP 562), so that ``python -m cosim`` starts by
installing its signal handling before numpy and fmpy are imported. The modules' names from
before the layers (``cosim.sweep``, ``cosim.engines``, ...) still import, as the same
modules (:data:`MOVED`); ``cosim.cli`` is now a package with the same names, and the former
``cosim.fmi`` is ``cosim.fmi.versions``.
"""

import sys
from importlib import import_module
from importlib.abc import Loader, MetaPathFinder
from importlib.machinery import ModuleSpec

__version__ = "0.1.0"
_WHERE = {
    "CosimError": "base.errors",
    "InputError": "base.errors",
    "SimulationError": "base.errors",
    "Master": "run.master",
    "Result": "run.results",
    "run_scenario": "api",
    "simulate": "api",
}
__all__ = [*sorted(_WHERE), "__version__"]

#: A module's name before the layers -> its place now (``cosim.<old>`` is ``cosim.<new>``).
MOVED = {
    "algorithms": "run.algorithms",
    "archives": "base.archives",
    "campaign": "campaigns.campaign",
    "checks": "run.checks",
    "contracts": "fmi.contracts",
    "converge": "tools.converge",
    "criteria": "campaigns.criteria",
    "engines": "interop.engines",
    "errors": "base.errors",
    "event_runner": "run.event_runner",
    "events": "config.events",
    "executor": "campaigns.executor",
    "export": "interop.export",
    "files": "base.files",
    "fingerprint": "fmi.fingerprint",
    "fmu_files": "fmi.fmu_files",
    "folders": "run.folders",
    "input_feed": "run.input_feed",
    "inputs": "config.inputs",
    "instance": "fmi.instance",
    "integration": "config.integration",
    "jobs": "campaigns.jobs",
    "master": "run.master",
    "memory": "base.memory",
    "model_exchange": "fmi.model_exchange",
    "names": "config.names",
    "observers": "run.observers",
    "pacing": "run.pacing",
    "pages": "campaigns.pages",
    "parameters": "config.parameters",
    "paths": "config.paths",
    "plots": "tools.plots",
    "plugins": "base.plugins",
    "pool": "fmi.pool",
    "process_guard": "cli.process_guard",
    "progress": "base.progress",
    "pythonfmu_guards": "fmi.pythonfmu_guards",
    "remote": "campaigns.remote",
    "replacing": "config.replacing",
    "results": "run.results",
    "scenario": "config.scenario",
    "scratch": "base.scratch",
    "ssp": "config.ssp",
    "ssp_writer": "interop.ssp_writer",
    "stop": "base.stop",
    "stream": "run.stream",
    "supervisor": "campaigns.supervisor",
    "sweep": "campaigns.sweep",
    "system": "run.system",
    "timing": "tools.timing",
    "tune": "campaigns.tune",
    "tune_spec": "campaigns.tune_spec",
}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(import_module(f".{_WHERE[name]}", __name__), name)
    if name in MOVED:
        return import_module(f".{MOVED[name]}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _Moved(MetaPathFinder, Loader):
    """Finds ``cosim.<old>`` (and what is below it) as the module that moved."""

    def find_spec(self, fullname, path=None, target=None):
        head, _, rest = fullname.partition(".")
        if head != __name__ or rest.partition(".")[0] not in MOVED:
            return None
        return ModuleSpec(fullname, self)

    def create_module(self, spec):
        old, _, below = spec.name.partition(".")[2].partition(".")
        new = f"{__name__}.{MOVED[old]}" + (f".{below}" if below else "")
        return import_module(new)

    def exec_module(self, module) -> None:
        """The module ran when it was imported under its own name."""


if not any(isinstance(finder, _Moved) for finder in sys.meta_path):
    sys.meta_path.insert(0, _Moved())  # before an editable install's finder of the old files
