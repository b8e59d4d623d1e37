"""``python -m cosim xcheck SCENARIO``: one exported SSP archive in three engines.

The scenario is exported (``export-ssp``) and the archive run by our master (Jacobi, as the
others couple), by libcosim (its SSP loader) and by ecos (its SSP loader). Compared, per
signal and per pair of engines, are the outputs of the components playing the roles
``plant`` and ``reference``, from t1 on:

* libcosim initializes inside its first step, so it observes nothing at t0;
* ecos reads outputs after it has passed the new values along the connections, so the
  outputs of FMUs with direct feedthrough (the controllers, the allocation) it reports are
  those for the next inputs. The plant and the reference have no direct feedthrough.

Both engines run FMI 2.0 only here (libcosim has no FMI 3.0) and know nothing of our events:
such scenarios are refused, one line, exit 2.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from cosim import api
from cosim.base.errors import InputError
from cosim.config.options import RunOptions
from cosim.config.ssp import load_ssp
from cosim.fmi.fmu_files import model_description
from cosim.interop.engines import need, recorded, run_ecos_ssp, run_libcosim_file
from cosim.interop.export import export_ssp

#: The roles whose outputs are compared: the components without direct feedthrough.
COMPARED_ROLES = ("plant", "reference")
#: The engines, in the order of the table.
ENGINES = ("cosim", "libcosim", "ecos")
NOTE = (
    "compared: the outputs of the plant and the reference from t1 on (libcosim observes "
    "nothing at t0; ecos reports the feedthrough outputs of the controllers and the "
    "allocation for the next inputs)"
)


def refuse(sc) -> None:
    """What libcosim and ecos cannot run: events, FMI 3.0 FMUs (an :class:`InputError`)."""
    if sc.events:
        raise InputError(
            f"xcheck: scenario {sc.name} has {len(sc.events)} events: libcosim and ecos run "
            "none of them"
        )
    for comp in sc.components:
        version = model_description(comp.fmu).fmiVersion
        if version != "2.0":
            raise InputError(
                f"xcheck: {comp.name} ({comp.fmu.name}) is FMI {version}: libcosim runs FMI "
                "1.0 and 2.0 FMUs only"
            )


def xcheck(scenario: str | Path, options: RunOptions | None = None) -> dict[str, Any]:
    """Run the scenario's archive in the three engines; the largest difference of every
    compared signal per pair, as JSON-ready values. ``options`` as
    :func:`cosim.api.prepare`."""
    for engine in ("libcosimpy", "ecospy"):  # before any work
        need(engine)
    sc = api.prepare(scenario, options)
    try:
        refuse(sc)
        with tempfile.TemporaryDirectory(prefix="cosim-xcheck-") as tmp:
            archive = export_ssp(sc, Path(tmp) / f"{sc.name}.ssp")
            loaded = load_ssp(archive, api.catalog(), workdir=Path(tmp) / "extracted")
            ours, _ = api.simulate(replace(loaded, algorithm="jacobi"))
            tables = {
                "cosim": recorded(ours),
                "libcosim": run_libcosim_file(
                    Path(tmp) / "extracted" / "SystemStructure.ssd", loaded
                ),
                "ecos": run_ecos_ssp(archive, loaded),
            }
    finally:
        api.cleanup(sc)
    compared = [c.name for c in sc.components if c.role in COMPARED_ROLES]
    columns = [c for c in tables["cosim"].columns if c.split(".", 1)[0] in compared and c != "time"]
    pairs = {}
    for a, b in itertools.combinations(ENGINES, 2):
        rows = {}
        for column in columns:
            diff = tables[a][column].to_numpy()[1:] - tables[b][column].to_numpy()[1:]
            rows[column] = float(np.max(np.abs(diff))) if diff.size else math.nan
        pairs[f"{a}-{b}"] = rows
    return {
        "scenario": sc.name,
        "controller": sc.controller,
        "step_size": sc.step_size,
        "stop_time": sc.stop_time,
        "rows": len(tables["cosim"]),
        "compared": columns,
        "differences": pairs,
        "note": NOTE,
    }


def table(found: dict[str, Any], tol: float | None = None) -> str:
    """The largest differences as a Markdown table, one row per signal."""
    pairs = list(found["differences"])
    lines = ["| signal | " + " | ".join(pairs) + " |", "|---|" + "---|" * len(pairs)]
    for column in found["compared"]:
        cells = []
        for pair in pairs:
            value = found["differences"][pair][column]
            mark = " **over**" if tol is not None and not value <= tol else ""
            cells.append(f"{value:.3g}{mark}")
        lines.append(f"| {column} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def worst(found: dict[str, Any]) -> tuple[str, str, float]:
    """The largest difference: (engine pair, signal, value)."""
    return max(
        ((pair, col, v) for pair, rows in found["differences"].items() for col, v in rows.items()),
        key=lambda item: item[2] if math.isfinite(item[2]) else math.inf,
    )


def verdict(found: dict[str, Any], tol: float) -> str:
    pair, column, value = worst(found)
    head = (
        f"{found['scenario']}: {len(found['compared'])} signals, {found['rows'] - 1} "
        f"communication points from t1; largest difference {value:.3g} ({column}, {pair})"
    )
    return f"{head}: {'within' if value <= tol else 'above'} --tol {tol:g}"
