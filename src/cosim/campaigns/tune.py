"""``python -m cosim tune``: constrained optimization of FMU parameters on the co-simulation.

Optuna's TPE sampler proposes the parameters; each trial runs every scenario with every
controller of the spec through :mod:`cosim.campaigns.executor` (here, a local pool or Dask) and gets
back metrics: parameters in, metrics out. The objective and each constraint's relative
violation go back to Optuna (``Trial.set_constraint``), whose constrained TPE ranks
infeasible trials by their total violation, so it is steered by how far a trial misses,
not only by whether it does.

Everything is in ``DIR/tune.db`` (Optuna's SQLite storage), committed as each trial ends.
Run again into DIR, a tune resumes: no finished trial is repeated; a trial left RUNNING
by a kill is marked failed and its parameters are asked again first. The sampler is
seeded afresh for each trial from the seed and the number of finished trials, so a serial
tune gives the same trials for the same seed, resumed or not. At the end (or with no trial
left to run) ``trials.csv``, ``best.ssv``, ``summary.json`` and ``tune.png`` are written
atomically.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim import api
from cosim.base import plugins, progress
from cosim.base.errors import CosimError, InputError
from cosim.base.stop import StopToken
from cosim.campaigns.executor import Executor
from cosim.campaigns.jobs import Job
from cosim.campaigns.options import SERIAL, EngineOptions
from cosim.campaigns.supervisor import TIMED_OUT
from cosim.campaigns.tune_spec import TuneSpec, scenario_label
from cosim.config import events
from cosim.config.fields import printable
from cosim.config.parameters import ParameterValue, ssv_bytes
from cosim.fmi import fingerprint
from cosim.fmi import versions as fmi
from cosim.run import folders, results
from cosim.run.checks import check_parameters, coerce_value, model_variables

STUDY = "tune"
OUTPUTS = ("tune.db", "trials.csv", "best.ssv", "summary.json", "tune.png", "index.html")
RESULT = "result"  # the user attribute holding a trial's worst values, where, error, time


@dataclass(frozen=True)
class Outcome:
    """How a tune ended: ``feasible`` (a trial met every constraint), a one-line ``line``."""

    feasible: bool
    line: str
    best: dict | None  # the best trial as in summary.json


# -------------------------------------------------------------------------- checks -------
def check(spec: TuneSpec) -> tuple[dict[str, str], dict[str, str]]:
    """Every run of a trial can be prepared, and every value a trial may set exists in its
    FMU with the right type: a parameter searched (or tied to one searched) over an
    interval is Real, each categorical value is of its variable's type. Fails before any
    run; returns what the runs depend on (:func:`cosim.fmi.fingerprint.parts`: the scenarios'
    content, the FMUs, the engine) and the FMI type of every value a trial sets."""
    depends: dict[str, str] = {}
    types = {}
    probe = {key: _probe_value(s) for key, s in spec.search.items() if "same_as" not in s}
    for scenario in spec.scenarios:
        cases = spec.cases_of(scenario)
        for controller in spec.controllers:
            job = Job(
                "check",
                scenario,
                controller,
                spec.stop_time,
                spec.parameter_sets,
                spec.inputs(probe, cases[0]),
                "tune",
            )
            sc = job.prepare()
            try:
                check_parameters(sc)
                types.update(_check_domains(spec, sc, probe, cases))
            finally:
                api.cleanup(sc)
            depends.update(fingerprint.parts([sc]))
    return depends, types


def _check_domains(spec: TuneSpec, sc, probe: dict, cases: tuple[dict, ...]) -> dict[str, str]:
    """The FMI type of each value a trial sets; every value it may take checked (the
    searched ones, and each of the scenario's ``cases``)."""
    types = {}
    given = [key for pset in spec.parameter_sets for key in pset.values]
    for key in [*given, *spec.inputs(probe, cases[0])]:
        comp, _, name = key.partition(".")
        if comp == events.PREFIX:  # an event's field: a number (checked as the job was made)
            types[key] = "Real"
            continue
        var = model_variables(sc.component(comp))[name]
        types[key] = fmi.kind(var)
        if key in cases[0]:
            for case in cases:
                where = f"{spec.path}: cases.{key}"
                coerce_value(var, case[key], f"{where}: {name} = {case[key]!r}")
            continue
        search = spec.search.get(key)
        if search is None:
            continue  # fixed: checked with the scenario
        source = search["same_as"] if "same_as" in search else key
        kind, args = next(iter(spec.search[source].items()))
        where = f"{spec.path}: search.{key}"
        if kind == "values":
            for value in args:
                coerce_value(var, value, f"{where}: {name} = {value!r}")
        elif not fmi.is_real(var):
            raise InputError(
                f"{where}: {name} is {var.type}, not Real: search it with values = [...]"
            )
    return types


def _probe_value(search: dict) -> ParameterValue:
    kind, args = next(iter(search.items()))
    return args[0] if kind == "values" else float(args[0])


def _distributions(spec: TuneSpec) -> dict:
    from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution

    out: dict[str, BaseDistribution] = {}
    for key, search in spec.search.items():
        kind, args = next(iter(search.items()))
        if kind == "uniform":
            out[key] = FloatDistribution(args[0], args[1])
        elif kind == "log_uniform":
            out[key] = FloatDistribution(args[0], args[1], log=True)
        elif kind == "values":
            out[key] = CategoricalDistribution(args)
    return out


def _sampler(spec: TuneSpec, finished: int):
    """The sampler for the next trial, seeded from the seed and ``finished`` trials."""
    import optuna

    seed = int(np.random.SeedSequence([spec.seed, finished]).generate_state(1)[0])
    if spec.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(
            seed=seed, multivariate=True, n_startup_trials=spec.startup_trials
        )


# ------------------------------------------------------------------------ the study ------
@contextlib.contextmanager
def _storage_errors(db: Path, opening: bool) -> Iterator[None]:
    """A storage that cannot be read (``opening``) or written ends the tune with one line.

    Optuna wraps SQLAlchemy's errors inside a session in ``StorageInternalError``."""
    from optuna.exceptions import StorageInternalError
    from sqlalchemy.exc import SQLAlchemyError

    try:
        yield
    except RuntimeError as exc:  # a storage of another Optuna version, a multi-objective study
        if not opening:
            raise
        raise InputError(f"{db} is not a tune's storage: {' '.join(str(exc).split())}") from None
    except (StorageInternalError, SQLAlchemyError) as exc:
        cause = exc.__cause__ or exc
        reason = " ".join(str(getattr(cause, "orig", None) or cause).split())
        if opening:
            raise InputError(
                f"{db} is not a tune's storage, or cannot be opened: {reason}"
            ) from None
        raise CosimError(
            f"cannot write {db}: {reason}; the trials finished before are "
            "kept: run it again into the same folder to resume"
        ) from None


def _study(spec: TuneSpec, out: Path, identity: str, depends: dict[str, str]):
    """The study in ``out/tune.db``: created, or resumed if it is this spec's, with the same
    scenario content, FMUs and engine (``depends``)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(
        f"sqlite:///{(out / 'tune.db').resolve()}", engine_kwargs={"connect_args": {"timeout": 30}}
    )
    direction = optuna.study.StudyDirection[spec.objective.direction.upper()]
    study = optuna.create_study(
        storage=storage, study_name=STUDY, direction=direction, load_if_exists=True
    )
    known = study.user_attrs.get("spec_sha256")
    if known is None and study.trials:
        raise InputError(f"{out}/tune.db holds a study without a spec: use another --out")
    if known is not None and known != identity:
        what = fingerprint.changes(study.user_attrs.get("depends", {}), depends)
        raise InputError(
            f"{out} holds a tune of another spec, seed, parameter set, scenario content, FMU "
            f"or engine ({'; '.join(what) or 'spec_sha256 differs'}): use another --out"
        )
    if study.direction != direction:
        raise InputError(f"{out}/tune.db holds a study in the other direction")
    _same_timeout(study, spec.run_timeout, out)
    study.set_user_attr("spec_sha256", identity)
    study.set_user_attr("depends", depends)
    study.set_user_attr("run_timeout", spec.run_timeout)
    return study


def _same_timeout(study, now: float | None, out: Path) -> None:
    """A resumed tune whose finished trials timed out under another ``run_timeout`` is
    refused: Optuna cannot forget a finished trial (its sampler has learned from it), so
    the two timeouts would mix in one search. Without such trials the timeout may change."""
    if "run_timeout" not in study.user_attrs and not study.trials:
        return
    then = study.user_attrs.get("run_timeout")
    if then == now:
        return
    timed = [t.number for t in _finished(study) if TIMED_OUT in str(_result(t).get("error"))]
    if timed:
        was = f"{then:g} s" if isinstance(then, int | float) else "another value"
        raise InputError(
            f"{out}: {len(timed)} finished trials timed out under run_timeout {was}, and "
            "a finished trial cannot be run again in the same search: resume with that "
            "timeout, or tune into another --out"
        )


def _requeue_running(study, searched: int) -> int:
    """Trials left RUNNING (a kill, a run that could not run here): mark them failed and
    ask their parameters again, before any new trial. A trial killed while it was being
    asked, before all ``searched`` parameters were stored, is only marked failed: the
    seeded sampler asks the same parameters again in its place."""
    from optuna.trial import TrialState

    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    queued = {
        t.user_attrs.get("requeued_from")
        for t in study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
    }
    for trial in stale:
        study.tell(trial.number, state=TrialState.FAIL)
        if trial.number not in queued and len(trial.params) == searched:
            study.enqueue_trial(trial.params, user_attrs={"requeued_from": trial.number})
    return len(stale)


def _finished(study) -> list:
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


# ------------------------------------------------------------------------- trials --------
def _jobs(spec: TuneSpec, number: int, params: dict) -> list[Job]:
    return [
        Job(
            f"{number}:{i}:{j}:{k}",
            scenario,
            controller,
            spec.stop_time,
            spec.parameter_sets,
            spec.inputs(params, case),
            "tune",
        )
        for i, scenario, j, controller in spec.runs()
        for k, case in enumerate(spec.cases_of(scenario))
    ]


def _label(spec: TuneSpec, job_id: str) -> tuple[str, str | None]:
    _, i, j, _ = job_id.split(":")
    return scenario_label(spec.scenarios[int(i)]), spec.controllers[int(j)]


def _case(spec: TuneSpec, job_id: str) -> str:
    """`` [key=value, ...]`` of a run's case, if it has one."""
    _, scenario, _, number = job_id.split(":")
    case = spec.cases_of(spec.scenarios[int(scenario)])[int(number)]
    if not case:
        return ""
    values = (f"{key}={v:g}" if isinstance(v, float) else f"{key}={v}" for key, v in case.items())
    return f" [{', '.join(values)}]"


def _value(row: dict, metric: str) -> float:
    value = row.get(metric)
    return math.nan if value is None or row.get("error") else float(value)


def _score(spec: TuneSpec, rows: list[dict]) -> tuple[float, dict, dict, dict, str]:
    """Objective, constraint values (relative violation), worst metric values and where,
    and the first error, of one trial's runs."""
    # each run with its scenario, controller and how messages name it (with its case)
    labelled = []
    for r in rows:
        scen, ctrl = _label(spec, r["run_id"])
        name = (f"{scen}/{ctrl}" if ctrl else scen) + _case(spec, r["run_id"])
        labelled.append((scen, ctrl, name, r))
    objective = spec.objective.value(
        [
            _value(r, spec.objective.metric)
            for scen, ctrl, _, r in labelled
            if spec.objective.takes(scen, ctrl)
        ]
    )
    violations, worst, where = {}, {}, {}
    for con in spec.constraints:
        runs = [(name, _value(r, con.metric)) for s, c, name, r in labelled if con.applies(c, s)]
        value = con.worst([v for _, v in runs])
        worst[con.id] = value
        violations[con.id] = con.violation(value)
        if runs and math.isfinite(value):
            where[con.id] = next(w for w, v in runs if v == value)
    errors = [f"{name}: {r['error']}" for _, _, name, r in labelled if r.get("error")]
    return objective, violations, worst, where, errors[0] if errors else ""


def _tell(study, trial, spec: TuneSpec, rows: list[dict]):
    """Give the trial's objective and constraints to the study; return the finished trial."""
    objective, violations, worst, where, error = _score(spec, rows)
    for key, value in violations.items():
        trial.set_constraint(key, value)
    trial.set_user_attr(
        RESULT,
        {  # one attribute: one storage transaction
            "worst": results.json_safe_items(worst),
            "where": where,
            "error": error,
            "wall_time": sum(r["wall_time"] for r in rows),
        },
    )
    return study.tell(trial, objective)


def _progress(spec: TuneSpec, quiet: bool, finished: list):
    """Show trials done, the best feasible so far and the time left, after each trial."""
    start = time.perf_counter()
    best = _best(spec, finished)
    feasible = sum(1 for t in finished if _feasible(t))

    def show(finished: list, ran: int) -> None:
        nonlocal best, feasible
        new = finished[-1]
        best = min((t for t in (best, new) if t is not None), key=_rank(spec))
        feasible += _feasible(new)
        if quiet:
            return
        elapsed = time.perf_counter() - start
        left = spec.trials - len(finished)
        eta = f", ETA {elapsed / ran * left:.0f} s" if ran and left > 0 else ""
        found = (
            f"best feasible {best.value:.6g} (trial {best.number})"
            if best is not None and _feasible(best) and math.isfinite(best.value)
            else "no feasible trial yet"
        )
        progress.show(
            f"tune [{len(finished)}/{spec.trials}] {found}, {feasible} feasible{eta}",
            last=left <= 0,
        )

    return show


def _feasible(trial) -> bool:
    return all(v <= 0.0 for v in trial.constraints.values())


def _total_violation(trial) -> float:
    return math.fsum(max(v, 0.0) for v in trial.constraints.values())


def _rank(spec: TuneSpec):
    """Sort key of trials, best first: feasible ones by objective, then the others by total
    violation (then objective); ties by trial number."""
    sign = 1.0 if spec.objective.direction == "minimize" else -1.0

    def key(t) -> tuple:
        if _feasible(t):
            return (0, sign * t.value, 0.0, t.number)
        return (1, _total_violation(t), sign * t.value, t.number)

    return key


def _best(spec: TuneSpec, trials: list):
    """The best feasible trial, else the least violating one (None: no trial)."""
    return min(trials, key=_rank(spec), default=None)


def run(
    spec: TuneSpec, out: Path, engine: EngineOptions = SERIAL, stop_token: StopToken | None = None
) -> Outcome:
    """Run (or resume) the tune into ``out`` on ``engine`` (its ``run_timeout`` over the
    spec's); write its results; say how it ended. Once ``stop_token`` is set it ends after
    the trials under way, keeping every finished one."""
    if engine.run_timeout is not None:
        spec = replace(spec, run_timeout=engine.run_timeout)
    depends, types = check(spec)
    identity = spec.sha256([f"{k}={v}" for k, v in sorted(depends.items())])
    out = Path(os.path.abspath(out))
    if out.exists() and not out.is_dir():
        raise InputError(f"output {out} is a file, not a folder")
    db = out / "tune.db"
    for name in OUTPUTS:
        results.check_writable(out / name)
    with Executor(
        engine.workers, engine.dask, engine.scheduler, stop_token, spec.run_timeout
    ) as executor:  # unreachable cluster: exit 2
        with folders.owned(out, "tune") as out:
            with _storage_errors(db, opening=True):
                study = _study(spec, out, identity, depends)
            with _storage_errors(db, opening=False):
                distributions = _distributions(spec)
                _requeue_running(study, len(distributions))
                _search(spec, study, distributions, executor, engine.quiet, out)
                if executor.stop:
                    raise CosimError(
                        f"tune interrupted: {len(_finished(study))} of "
                        f"{spec.trials} trials are in {db}; run it again into "
                        "the same folder to resume"
                    )
                try:
                    return write(spec, study, out, identity, types)
                except InputError as exc:  # a full disk, say: the trials are in tune.db
                    raise CosimError(
                        f"{exc}; the trials are kept in {db}: run it again "
                        "into the same folder to write the results"
                    ) from None


def _search(
    spec: TuneSpec, study, distributions: dict, executor: Executor, quiet: bool, out: Path
) -> None:
    """Ask, run and tell trials until the budget is spent (or an interrupt)."""
    finished = _finished(study)
    show = _progress(spec, quiet, finished)
    ran = 0
    while not executor.stop and len(finished) < spec.trials:
        # trials asked again after a kill come first in the batch (Optuna pops them)
        size = min(spec.parallel_trials, spec.trials - len(finished))
        trials: dict[int, Any] = {}
        for _ in range(size):
            study.sampler = _sampler(spec, len(finished) + len(trials))
            trial = study.ask(distributions)
            trials[trial.number] = trial
        jobs = {n: _jobs(spec, n, t.params) for n, t in trials.items()}
        rows: dict[int, list[dict]] = {n: [] for n in jobs}
        # closed on any exit, so that a pool it runs on can be stopped cleanly
        with contextlib.closing(executor.map([j for js in jobs.values() for j in js])) as done:
            for row in done:
                number = int(row["run_id"].split(":")[0])
                if row["error_kind"] == "environment":
                    _requeue_running(study, len(distributions))  # not the parameters' fault
                    raise CosimError(
                        f"tune stopped: a run of trial {number} could not run here: "
                        f"{row['error']}; {len(finished)} finished trials are kept in "
                        f"{out / 'tune.db'}: run it again into the same folder to resume"
                    )
                rows[number].append(row)
                if len(rows[number]) == len(jobs[number]):
                    finished.append(_tell(study, trials[number], spec, rows[number]))
                    ran += 1
                    show(finished, ran)


# ------------------------------------------------------------------------ results --------
def _result(trial) -> dict:
    return {
        "worst": {},
        "where": {},
        "error": "",
        "wall_time": None,
        **trial.user_attrs.get(RESULT, {}),
    }


def table(spec: TuneSpec, trials: list) -> pd.DataFrame:
    """One row per finished trial: parameters, objective, each constraint's worst value,
    the worst relative violation, feasible, error."""
    rows = []
    for t in trials:
        result = _result(t)
        worst = result["worst"]
        row = {
            "trial": t.number,
            **spec.inputs(t.params),
            f"objective:{spec.objective.metric}": t.value,
        }
        for con in spec.constraints:
            row[con.id] = worst.get(con.id)
        row["worst_violation"] = max(t.constraints.values(), default=None)
        row["feasible"] = _feasible(t)
        row["error"] = result["error"]
        row["wall_time"] = result["wall_time"]
        rows.append(row)
    return pd.DataFrame(rows)


def _misses(spec: TuneSpec, trial) -> str:
    """How the trial misses its constraints, in the metrics' own units."""
    result = _result(trial)
    worst, where = result["worst"], result["where"]
    parts = []
    for con in spec.constraints:
        violation = trial.constraints.get(con.id, math.inf)
        if violation <= 0:
            continue
        value = worst.get(con.id)
        sign = ">" if con.kind == "max" else "<"
        if value is None:
            why = f" ({result['error']})" if result["error"] else ""
            parts.append(f"{con.metric} has no value{why}")
        else:
            parts.append(
                f"{con.metric} = {value:.4g} {sign} {con.bound:g} on "
                f"{where.get(con.id, '?')} (by {abs(value - con.bound):.3g})"
            )
    return "; ".join(parts)


def _ssv(spec: TuneSpec, trial, feasible: bool, types: dict[str, str]) -> bytes:
    """The trial's values (over the parameter sets the tune ran on), typed as their FMUs
    declare them."""
    values: dict[str, ParameterValue] = {}
    for pset in spec.parameter_sets:
        values.update(pset.values)
    values.update(spec.inputs(trial.params))
    for key, value in values.items():
        if types.get(key) in ("Integer", "Enumeration"):
            values[key] = int(value)
        elif types.get(key) == "Real":
            values[key] = float(value)
    metric = spec.objective.metric
    state = (
        "feasible"
        if feasible
        else ("INFEASIBLE, the least-violating trial: " + _misses(spec, trial))
    )
    return ssv_bytes(
        values,
        "tune-best",
        printable(
            f"trial {trial.number} of {spec.path.name}: {spec.objective.aggregate} {metric} = "
            f"{trial.value:.6g}; {state}"
        ),
    )


def page(frame: pd.DataFrame, spec: TuneSpec, path: Path) -> Path:
    """The tune's page: the objective of every trial (feasible green, infeasible red) and
    the sortable table of trials (:func:`cosim.campaigns.pages.campaign_page`)."""
    import plotly.graph_objects as go

    from cosim.campaigns.pages import FAILED, PASSED, campaign_page

    objective = f"objective:{spec.objective.metric}"
    fig = go.Figure()
    for ok, colour, name in ((True, PASSED, "feasible"), (False, FAILED, "infeasible")):
        chosen = frame[frame.feasible.astype(bool) == ok] if len(frame) else frame
        fig.add_trace(
            go.Scatter(x=chosen.trial if len(chosen) else [], y=chosen[objective]
                       if len(chosen) else [], mode="markers", name=name,
                       marker={"color": colour, "size": 7})
        )  # fmt: skip
    fig.update_layout(
        title="objective by trial", height=420, xaxis_title="trial", yaxis_title=objective
    )
    return campaign_page(frame, path, f"tune {spec.path.stem}", "feasible", (fig,))


def write(spec: TuneSpec, study, out: Path, identity: str, types: dict[str, str]) -> Outcome:
    """``trials.csv``, ``best.ssv``, ``summary.json`` and ``tune.png``; the outcome."""
    from optuna.trial import TrialState

    trials = _finished(study)
    best = _best(spec, trials)
    frame = table(spec, trials)
    results.write_text(out / "trials.csv", frame.to_csv(index=False))
    feasible = best is not None and _feasible(best)
    info = (
        None
        if best is None
        else {
            "trial": best.number,
            "feasible": feasible,
            "objective": results.json_number(best.value),
            "parameters": spec.inputs(best.params),
            "constraints": {k: results.json_number(v) for k, v in best.constraints.items()},
            "worst": _result(best)["worst"],
        }
    )
    summary = {
        "spec": str(spec.path),
        "spec_sha256": identity,
        "seed": spec.seed,
        "sampler": spec.sampler,
        "trials": len(trials),
        "failed_trials": len(study.get_trials(deepcopy=False, states=(TrialState.FAIL,))),
        "feasible": int(frame.feasible.sum()) if len(frame) else 0,
        "objective": {
            "metric": spec.objective.metric,
            "aggregate": spec.objective.aggregate,
            "direction": spec.objective.direction,
        },
        "constraints": [con.id for con in spec.constraints],
        "best": info,
    }
    if best is not None:
        results.write_text(out / "best.ssv", _ssv(spec, best, feasible, types).decode("utf-8"))
    results.write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    plot(frame, spec, out / "tune.png")
    page(frame, spec, out / "index.html")
    if best is None:
        return Outcome(False, "no trial finished", info)
    if not math.isfinite(best.value) and (
        feasible or not any(math.isfinite(t.value) for t in trials)
    ):
        error = _result(best)["error"]
        who = "feasible trial" if feasible else "trial"
        return Outcome(
            False,
            f"no {who} in {len(trials)} gave the objective a value; trial "
            f"{best.number}: {error or _no_value(spec.objective.metric)}",
            info,
        )
    if feasible:
        line = (
            f"best feasible trial {best.number}: {spec.objective.aggregate} "
            f"{spec.objective.metric} = {best.value:.6g} ({summary['feasible']} of "
            f"{len(trials)} trials feasible)"
        )
        return Outcome(True, line, info)
    line = (
        f"no feasible trial in {len(trials)}: the least-violating is trial {best.number}, "
        f"{_misses(spec, best)}"
    )
    return Outcome(False, line, info)


def _no_value(metric: str) -> str:
    """Why a metric of runs that ran has no value (as its metric set explains it)."""
    why = plugins.registry().why_nan(metric)
    return f"{metric} is NaN: {why}" if why else f"{metric} is NaN in these runs"


def plot(frame: pd.DataFrame, spec: TuneSpec, path: Path) -> Path:
    """Objective against the worst relative constraint violation; feasible points marked,
    the best one starred, the Pareto front (both minimized; the objective negated when
    maximized) drawn. Without constraints: against the trial number, with the best so far
    (the front of that pair)."""
    from cosim.tools.plots import plt, save_figure

    units = plugins.registry().metric_units()

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    objective = f"objective:{spec.objective.metric}"
    constrained = bool(spec.constraints)
    if len(frame):
        x = pd.to_numeric(
            frame.worst_violation if constrained else frame.trial, errors="coerce"
        ).to_numpy(dtype=float)
        y = pd.to_numeric(frame[objective], errors="coerce").to_numpy()
        shown = np.isfinite(x) & np.isfinite(y)
        ok = frame.feasible.to_numpy(dtype=bool)
        ax.scatter(x[shown & ok], y[shown & ok], s=22, color="tab:green", label="feasible")
        ax.scatter(x[shown & ~ok], y[shown & ~ok], s=16, color="tab:gray", label="infeasible")
        sign = 1.0 if spec.objective.direction == "minimize" else -1.0
        front = _front(x[shown], sign * y[shown])
        if len(front):
            ax.step(
                x[shown][front],
                y[shown][front],
                where="post",
                color="black",
                linewidth=1,
                label="Pareto front" if constrained else "best so far",
            )
        if (shown & ok).any():
            best = np.flatnonzero(shown & ok)[np.argmin(sign * y[shown & ok])]
            ax.scatter(
                [x[best]],
                [y[best]],
                marker="*",
                s=160,
                color="tab:red",
                label=f"best feasible (trial {frame.trial.iloc[best]})",
                zorder=3,
            )
        if (~shown).any():
            ax.set_title(
                f"{int((~shown).sum())} trial(s) without a value not shown", fontsize="small"
            )
        if constrained:
            ax.axvline(0.0, color="tab:red", linewidth=0.8, linestyle="--")
        values = y[shown]
        if len(values) and values.min() > 0 and values.max() > 10 * values.min():
            ax.set_yscale("log")
    ax.set_xlabel(
        "worst constraint violation, relative to its bound [1] (<= 0: met)"
        if constrained
        else "trial"
    )
    ax.set_ylabel(
        f"{spec.objective.aggregate} {spec.objective.metric} "
        f"[{units.get(spec.objective.metric, '1')}]"
    )
    ax.legend(fontsize="small")
    fig.tight_layout()
    return save_figure(fig, path)


def _front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both ``x`` and ``y``, by ``x``."""
    order = np.lexsort((y, x))
    keep, best = [], math.inf
    for i in order:
        if y[i] < best:
            keep.append(i)
            best = y[i]
    return np.array(keep, dtype=int)
