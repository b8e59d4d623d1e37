"""Python entry points: run a scenario and get a DataFrame, or write CSV results."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cosim.base import plugins, scratch
from cosim.base.errors import InputError
from cosim.base.stop import StopToken
from cosim.config import names as name_map
from cosim.config import scenario as scenarios
from cosim.config.catalog import Catalog
from cosim.config.options import RunOptions, merged
from cosim.config.paths import results_dir
from cosim.config.ssp import load_ssp
from cosim.fmi import fingerprint
from cosim.run import results
from cosim.run.master import Master
from cosim.run.observers import Observer, OutputLimit, Progress
from cosim.run.results import Result, RunFailed

#: The largest CSV a run writes unless told otherwise (the 1-hour mission writes ~0.3 GiB).
MAX_CSV_BYTES = 10 * 2**30


def catalog() -> Catalog:
    """What the registered plugins add to reading scenarios (loads them, once): their
    scenario folders, the commands that are never scenarios, the ``[metrics]`` options."""
    registry = plugins.registry()
    return Catalog(
        scenario_folders=tuple(registry.scenario_folders),
        commands=(*plugins.ENGINE_COMMANDS, *registry.commands),
        metric_options=registry.metric_options(),
    )


def load(scenario: str | Path) -> scenarios.Scenario:
    """A scenario by name, TOML path or SSP archive (``.ssp``: extracted into a temporary
    folder, :func:`cleanup` removes it), read with the registered plugins' :func:`catalog`."""
    if str(scenario).endswith(".ssp"):
        return load_ssp(Path(scenario), catalog())
    return scenarios.load(scenario, catalog())


def prepare(
    scenario: str | Path | scenarios.Scenario, options: RunOptions | None = None, **keywords: Any
) -> scenarios.Scenario:
    """Load a scenario (name, path or loaded) and apply the run ``options``
    (:class:`~cosim.config.options.RunOptions`), or its fields as keyword arguments
    (``controller=``, ``replace=``, ``names=``, ``step=``, ``stop=``, ``algorithm=``,
    ``parameter_sets=``, ``events=``, ``inputs=``) over them.
    """
    o = merged(options, keywords)
    sc = scenario if isinstance(scenario, scenarios.Scenario) else load(scenario)
    try:
        sc = sc.with_options(
            controller=o.controller,
            replace={k: Path(v) for k, v in (o.replace or {}).items()},
            step=o.step,
            stop=o.stop,
            algorithm=o.algorithm,
        )
        for name, file in (o.names or {}).items():
            mapping = name_map.read(Path(file), f"--names {name}")
            sc = sc.with_names(name, mapping, str(Path(file).resolve()))
        for pset in o.parameter_sets:
            sc = sc.with_parameters(pset)
        if o.events:
            sc = sc.with_events(o.events)
        if o.inputs:
            sc = sc.with_inputs(o.inputs)
    except BaseException:
        if not isinstance(scenario, scenarios.Scenario):
            cleanup(sc)
        raise
    return sc


def metric_options(scenario: str | Path | scenarios.Scenario) -> dict[str, Any]:
    """The scenario's ``[metrics]`` table (the windows its metrics are taken over: numbers,
    keyword arguments of the registered metric functions)."""
    if isinstance(scenario, scenarios.Scenario):
        return dict(scenario.metric_options)
    sc = load(scenario)
    try:
        return dict(sc.metric_options)
    finally:
        cleanup(sc)


def cleanup(sc: scenarios.Scenario) -> None:
    """Remove the temporary folder of an extracted SSP archive, if any."""
    if sc.extracted is not None:
        scratch.release(sc.extracted)


def simulate(
    scenario: str | Path | scenarios.Scenario,
    progress: Progress | None = None,
    stop_token: StopToken | None = None,
    observers: Sequence[Observer] = (),
    options: RunOptions | None = None,
    **keywords: Any,
) -> tuple[Result, list[str]]:
    """Run a scenario; return the result and any warnings. Options as :func:`prepare`;
    ``stop_token`` ends the run at the next step boundary once set; ``observers`` watch
    (and may act on) every step (:mod:`cosim.run.observers`)."""
    sc = prepare(scenario, merged(options, keywords))
    try:
        master = Master(sc)
        return master.run(progress, stop_token=stop_token, observers=observers), master.warnings
    finally:
        if not isinstance(scenario, scenarios.Scenario):
            cleanup(sc)


def scenario_name(scenario: str | Path) -> str:
    """The name of a scenario (file or name), without running or extracting it."""
    if str(scenario).endswith(".ssp"):
        return Path(scenario).stem
    return scenarios.load(scenario, catalog()).name


def run_scenario(
    scenario: str | Path | scenarios.Scenario,
    options: RunOptions | None = None,
    *,
    progress: Progress | None = None,
    stop_token: StopToken | None = None,
    observers: Sequence[Observer] = (),
    **keywords: Any,
):
    """Run a scenario and return its result as a pandas DataFrame (``time`` first).

    Options: ``controller`` (a controller table of the scenario), ``replace`` ({role or
    component: FMU path}),
    ``step`` and ``stop`` [s],
    ``parameter_sets`` (:class:`~cosim.config.parameters.ParameterSet`, e.g. ``read_ssv(path)``).
    """
    result, _ = simulate(scenario, progress, stop_token, observers, merged(options, keywords))
    return result.to_dataframe()


def output_path(out: str | Path | None, sc: scenarios.Scenario, suffix: str = ".csv") -> Path:
    """Where a run's CSV (or ``suffix`` file) goes: ``out``, or :func:`default_output`'s
    name in the folder ``out`` names (an existing folder, or a path ending in ``/``)."""
    if out is None:
        return default_output(sc, suffix)
    text = str(out)
    results.check_name(Path(text))
    if text.endswith(("/", os.sep)) or Path(text).is_dir():
        return Path(text) / default_output(sc, suffix).name
    return Path(text)


def default_output(sc: scenarios.Scenario, suffix: str = ".csv") -> Path:
    """``results/<scenario>-<controller>.csv`` (or ``suffix``)."""
    controller = f"-{sc.controller}" if sc.controller else ""
    return results_dir() / f"{sc.name}{controller}{suffix}"


#: Suffixes of the files a run reads or other commands write: never a run's result.
OTHER_KINDS = (".json", ".toml", ".fmu", ".ssp", ".ssv")


def choose_format(out: str | Path | None, chosen: str | None) -> str:
    """The format of a run's result: ``chosen`` (``--format``), else the one ``out``'s
    suffix names, else CSV. A suffix naming the other format, or not that of ``chosen``, a
    suffix of another kind of file (:data:`OTHER_KINDS`) and a partial result's name
    (``.incomplete.csv``) are an :class:`InputError`; no suffix (or another) is CSV."""
    text = str(out or "")
    path = Path(text)
    if chosen is not None and chosen not in results.FORMATS:
        raise InputError(f"--format must be one of {', '.join(results.FORMATS)}")
    if text.endswith(("/", os.sep)) or _is_folder(path):  # the file gets the default name
        return chosen or "csv"
    named = {".csv": "csv", ".parquet": "parquet"}.get(path.suffix.lower())
    if out is not None and path.suffix.lower() in OTHER_KINDS:
        raise InputError(
            f"output {out}: a {path.suffix} file is not a run's result; give a .csv or "
            ".parquet name"
        )
    if out is not None and path.stem.endswith(".incomplete"):
        raise InputError(
            f"output {out}: {path.name} is the name of a failed run's partial result; "
            "choose another name"
        )
    if chosen is not None and path.suffix and path.suffix.lower() != results.FORMATS[chosen][1]:
        raise InputError(f"--format {chosen}: the output {out} names a {path.suffix} file")
    return chosen or named or "csv"


def _is_folder(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:  # a name too long: output_path says so
        return False


def run_to_csv(
    scenario: str | Path,
    out: str | Path | None = None,
    *,
    progress: Progress | None = None,
    stop_token: StopToken | None = None,
    observers: Sequence[Observer] = (),
    max_output: float = MAX_CSV_BYTES,
    result_format: str | None = None,
    options: RunOptions | None = None,
    **keywords: Any,
) -> tuple[Path, list[str]]:
    """Run and write the CSV and sidecar; if the run fails write ``<name>.incomplete.csv``.

    ``out`` may be a folder (existing, or written with a trailing ``/``): the file is then
    ``<scenario>-<controller>.csv`` in it. The rows go to disk while the run goes (memory
    stays flat for any length), into a temporary file renamed into place at the end. A
    second run writing the same file at the same time is refused, and so is, before its
    first step, a run whose CSV would exceed ``max_output`` bytes. A successful run removes
    the ``.incomplete.csv`` an earlier failed run left; a failed one removes the result of
    an earlier run, so that only the ``.incomplete.csv`` stays. ``result_format``
    ``"parquet"`` writes Parquet instead (:func:`choose_format`), with the same sidecar.
    """
    chosen = choose_format(out, result_format)
    writer, suffix = results.FORMATS[chosen]
    sc = prepare(scenario, merged(options, keywords))
    stream = None
    try:
        named = output_path(out, sc, suffix)
        out = Path(os.path.abspath(named))  # where it goes even if an FMU changes folder
        for other, (_, its_suffix) in results.FORMATS.items():
            twin = out.with_suffix(its_suffix)
            if other != chosen and (twin.exists() or results.incomplete_path(twin).exists()):
                raise InputError(
                    f"output {out}: {twin.name} beside it would share its sidecar "
                    f"{results.sidecar_path(out).name}: remove it or choose another name"
                )
        refuse_overwriting(result_files(out), sc)
        stream = writer(out)
        master = Master(sc)
        try:
            result = master.run(
                progress,
                sink=stream.write,
                stop_token=stop_token,
                observers=[OutputLimit(max_output), *observers],
            )
        except RunFailed as exc:  # diverged, an FMU failed, or interrupted: the rows done
            partial = stream.finish(exc.result, results.incomplete_path(out))
            results.remove(out)  # an earlier run's result does not stay beside this failure
            exc.partial = partial
            exc.args = (f"{exc}; partial result in {partial}",)
            raise
        except BaseException:
            stream.discard()
            raise
        stream.finish(result)
        results.remove(results.incomplete_path(out))  # a partial result of an earlier run
        return named, master.warnings
    finally:
        if stream is not None:
            stream.close()
        cleanup(sc)


def read_files(sc: scenarios.Scenario) -> dict[Path, str]:
    """What a run of ``sc`` reads, resolved, with how to name it: the scenario file, its
    FMUs, its input tables, the parameter sets applied on top and the files its string
    parameters name."""
    found: dict[Path, str] = {}

    def add(path: Path, label: str) -> None:
        try:
            found[Path(path).resolve()] = label
        except (OSError, RuntimeError):  # a link loop names nothing to protect
            pass

    add(sc.path, f"the scenario {sc.path}")
    for comp in sc.components:
        add(comp.fmu, f"the FMU {comp.fmu}")
        for name, file in fingerprint.named_files(comp.parameters):
            add(file, f"the file {file} ({comp.name}.{name})")
    for table in sc.inputs:
        add(table.path, f"the input table {table.source}")
    for file in sc.parameter_files:
        add(file, f"the parameter set {file}")
    for comp in sc.components:
        if comp.names_from not in ("", "scenario"):
            add(Path(comp.names_from), f"the names file {comp.names_from}")
    return found


def refuse_overwriting(outputs: Sequence[Path], sc: scenarios.Scenario) -> None:
    """No output replaces a file the run reads (the scenario, an FMU, a table, a file a
    parameter names): an :class:`InputError` naming both."""
    read = read_files(sc)
    for written in outputs:
        try:
            target = Path(written).resolve()
        except (OSError, RuntimeError):
            continue
        if target in read:
            raise InputError(
                f"output {written}: writing it would replace {read[target]}, which this "
                "run reads; choose another name"
            )


def check_outputs(
    scenario: str | Path,
    outputs: Sequence[Path],
    options: RunOptions | None = None,
    **keywords: Any,
) -> None:
    """:func:`refuse_overwriting` for a command that prepares the scenario itself."""
    sc = prepare(scenario, merged(options, keywords))
    try:
        refuse_overwriting(outputs, sc)
    finally:
        cleanup(sc)


def result_files(out: Path) -> list[Path]:
    """The files a run writing ``out`` may write: it, its sidecar, its partial result and
    the partial result's sidecar."""
    partial = results.incomplete_path(out)
    return [out, results.sidecar_path(out), partial, results.sidecar_path(partial)]
