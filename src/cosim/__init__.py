"""auv-cosim's generic FMI 2.0 and 3.0 co-simulation master and command line.

The names below load on first use (PEP 562), so that ``python -m cosim`` starts by
installing its signal handling before numpy and fmpy are imported.
"""

from importlib import import_module

__version__ = "0.1.0"
_WHERE = {
    "CosimError": "errors",
    "InputError": "errors",
    "SimulationError": "errors",
    "Master": "master",
    "Result": "results",
    "run_scenario": "api",
    "simulate": "api",
}
__all__ = [*sorted(_WHERE), "__version__"]


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
