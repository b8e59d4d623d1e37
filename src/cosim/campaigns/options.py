"""Where and how the runs of a campaign or a tune go, declared once (the command line builds
them from its arguments: :func:`cosim.cli.options.engine_of`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EngineOptions:
    """``workers`` local processes (1: serially, in this one), or Dask: ``dask="local"``
    (a LocalCluster of ``workers`` processes) or the cluster at ``scheduler``
    (``tcp://host:port``); ``run_timeout`` [s] ends a run that takes longer as an error
    (None: the campaign's or the spec's own); ``quiet``: no progress."""

    workers: int = 1
    dask: str | None = None
    scheduler: str | None = None
    run_timeout: float | None = None
    quiet: bool = False


#: The default: every run serially, in this process, with progress.
SERIAL = EngineOptions()
