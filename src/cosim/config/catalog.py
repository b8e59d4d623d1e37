"""What the loaders know of the plugins, handed to them: never looked up by them.

Reading a scenario needs three things the study's plugin adds: the folders of named
scenarios, the names that are commands (never scenarios) and the options a ``[metrics]``
table may set. :func:`cosim.api.catalog` builds a :class:`Catalog` from the registry
(:mod:`cosim.base.plugins`, loaded once); the loaders take it as an argument, so reading a
scenario file loads no plugin. :data:`BARE` is the engine's alone: no plugin at all.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from cosim.config import paths


@dataclass(frozen=True)
class Catalog:
    """The plugins' part of reading scenarios.

    ``scenario_folders``: registered folders of named scenarios, searched after
    ``COSIM_SCENARIO_DIR``; ``commands``: names that are never scenarios (the CLI's
    subcommands); ``metric_options``: the keys of a ``[metrics]`` table, each with its kind
    (``"positive"`` or ``"finite"``).
    """

    scenario_folders: tuple[Path, ...] = ()
    commands: tuple[str, ...] = ()
    metric_options: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # read-only, as the rest (a copy: the caller's dict may change)
        object.__setattr__(self, "metric_options", MappingProxyType(dict(self.metric_options)))

    def folders(self) -> list[Path]:
        """The folders searched for named scenarios, in order (:mod:`cosim.config.paths`)."""
        return paths.scenario_dirs(self.scenario_folders)


#: No plugin: the folders of ``COSIM_SCENARIO_DIR`` only, no command names, no metric options.
BARE = Catalog()
