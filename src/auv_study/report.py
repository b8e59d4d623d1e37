"""``python -m cosim report``: run the paper's scenarios and the robustness set, write HTML.

The report is one self-contained ``index.html`` with the claims table and its marks, the
metrics of every run, interactive figures (plotly, its library embedded once: the page works
with no network; :mod:`auv_study.interactive`) and the parameters and FMU versions used; the
CSVs and the PNG figures (matplotlib, for papers) stay beside it, linked. It writes only
into a new folder or its own (:func:`cosim.run.folders.claim`), and is built in a staging folder
inside it whose files then replace only their own names there (a user's other files stay),
so a failed or interrupted report leaves what was there. A run that fails is shown as
failed; the report goes on.
"""

from __future__ import annotations

import html
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from cosim import __version__, api
from cosim.base import files
from cosim.base.errors import CosimError
from cosim.campaigns import pages, sweep
from cosim.campaigns.options import EngineOptions
from cosim.run import folders
from cosim.run.results import Interrupted, write_text

from . import claims, current_campaign, figures, interactive
from .compare import PAPER
from .metrics import metrics
from .plugin import scenario_folder

ROBUST = (
    "backstepping",
    "hybrid",
    "hybrid-gamma0",
    "hybrid-no-integral",
    "hybrid-no-integral-gamma0",
    "hybrid-saturated",
    "hybrid-saturated-antiwindup",
)
SETS = (
    ("broken-line", PAPER),
    ("helix", PAPER),
    ("helix", ("switching",)),
    ("broken-line-robust", ROBUST),
    ("helix-robust", ROBUST),
    ("helix-thruster-loss", (*PAPER, "hybrid-blind")),  # an event on the time axis
)
#: The campaign the report sweeps: the helix Monte Carlo (20 runs, about 15 s).
CAMPAIGN = scenario_folder() / "campaigns" / "helix-monte-carlo.toml"
SHOWN = (
    "peak_u_c_start",
    "peak_w_c_start",
    "peak_T1_window",
    "peak_T3_start",
    "fraction_over_limit",
    "rms_position_error_after",
    "final_position_error",
    "settling_time",
    "chattering_index",
    "control_effort",
)

CSS = """
body { font-family: sans-serif; margin: 2em auto; max-width: 70em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
td, th { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td.text { text-align: left; }
.reproduced { background: #c8f0c8; } .direction { background: #fff1b8; }
.not { background: #f6c6c6; } .failed { background: #f6c6c6; }
img { max-width: 48%; margin: 0.3em; border: 1px solid #ddd; }
.figure { border: 1px solid #ddd; margin: 0.5em 0; }
.pngs a { margin-right: 1em; }
"""


def _run_set(
    scenario: str, controllers: tuple[str, ...], folder: Path, log, stop_token=None
) -> tuple:
    runs, failures, meta = {}, {}, {}
    for ctrl in controllers:
        log(f"{scenario} {ctrl}")
        try:
            path, _ = api.run_to_csv(
                scenario, folder / f"{scenario}-{ctrl}.csv", controller=ctrl, stop_token=stop_token
            )
        except Interrupted:
            raise  # stop the report, not one cell of it
        except CosimError as exc:
            failures[ctrl] = str(exc)
            continue
        runs[ctrl] = figures.read_run(path)
        meta[ctrl] = figures.read_sidecar(path)
    return runs, failures, meta


def _real_table(rows: list[dict]) -> str:
    head = (
        "<tr><th>scenario</th><th>plant</th><th>controller</th><th>max error, last 10 s "
        "[m]</th><th>max error after t_a [m]</th><th>final error [m]</th>"
        "<th>time with demanded |T| &gt; 1</th></tr>"
    )
    body = "".join(
        f'<tr><td class="text">{html.escape(r["scenario"])}</td>'
        f'<td class="text">{html.escape(r["plant"])}</td>'
        f'<td class="text">{html.escape(r["controller"])}</td>'
        f"<td>{r['max_position_error_last']:.3g}</td>"
        f"<td>{r['max_position_error_after']:.3g} (t_a = {r['after']:g} s)</td>"
        f"<td>{r['final_position_error']:.3g}</td>"
        f"<td>{100 * r['fraction_over_limit']:.1f} %</td></tr>"
        for r in rows
    )
    return f"<table>{head}{body}</table>"


def _campaign(path: Path, folder: Path, stop_token) -> str:
    """The campaign ``path`` swept into ``folder`` (serially), as a report section."""
    from cosim.campaigns import campaign, sweep

    title = f"<h2>Validation campaign: {html.escape(path.stem)}</h2>"
    try:
        serial = EngineOptions(quiet=True)
        table = sweep.run(campaign.load(path), folder, serial, stop_token=stop_token)
    except CosimError as exc:
        if stop_token:  # interrupted: the report ends, as for a run
            raise
        return f'{title}<p class="failed">campaign not run: {html.escape(str(exc))}</p>'
    return (
        f"{title}<p>The shipped campaign <code>scenarios/campaigns/{html.escape(path.name)}"
        '</code>: its criteria decide pass or fail; <a href="campaign/index.html">its own '
        'page</a>, <a href="campaign/table.csv">table.csv</a>.</p>' + pages.campaign_body(table)
    )


def _finished(folder: Path, table, into: Path) -> str:
    """A campaign run before (its folder ``folder`` and ``table``) as a report section, with
    the current envelope's table and figure when it varies the current."""
    title = f"<h2>Campaign run before: {html.escape(folder.name)}</h2>"
    said = f"<p>From <code>{html.escape(str(folder))}</code>, as it was when the report ran.</p>"
    extra = ""
    if current_campaign.applies(table):
        runs = pages.run_rows(table)
        into.mkdir(parents=True, exist_ok=True)
        png = current_campaign.figure(runs, into / "current-envelope.png")
        extra = current_campaign.html_table(runs) + (
            f'<p><img src="{html.escape(png.relative_to(into.parent).as_posix())}" '
            'alt="worst error and thrust against the current"></p>'
        )
    return title + said + extra + pages.campaign_body(table)


def _metrics_table(found: dict[str, dict[str, float]], failures: dict[str, str]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in [*found, *failures])
    rows = []
    for key in SHOWN:
        cells = "".join(f"<td>{m[key]:.4g}</td>" for m in found.values())
        cells += "".join('<td class="failed">failed</td>' for _ in failures)
        rows.append(f'<tr><td class="text">{key}</td>{cells}</tr>')
    fails = "".join(
        f'<p class="failed">{html.escape(c)} failed: {html.escape(msg)}</p>'
        for c, msg in failures.items()
    )
    return f"<table><tr><th>metric</th>{head}</tr>{''.join(rows)}</table>{fails}"


def _claims_table(rows: list[dict]) -> str:
    css = {
        claims.REPRODUCED: "reproduced",
        claims.DIRECTION: "direction",
        claims.NOT_REPRODUCED: "not",
    }
    body = "".join(
        f'<tr><td>{r["id"]}</td><td class="text">{r["scenario"]}</td>'
        f'<td class="text">{html.escape(r["text"])}</td><td>{html.escape(r["paper"])}</td>'
        f"<td>{r['backstepping']:.3g}</td><td>{r['hybrid']:.3g}</td>"
        f'<td class="{css[r["mark"]]}">{r["mark"]}</td></tr>'
        for r in rows
    )
    return (
        '<table id="claims"><tr><th>claim</th><th>scenario</th><th>quantity</th>'
        "<th>paper: backstepping / hybrid</th><th>ours: backstepping</th>"
        f"<th>ours: hybrid</th><th>mark</th></tr>{body}</table>"
    )


def _provenance(meta: dict) -> str:
    if not meta:
        return ""
    first = next(iter(meta.values()))
    rows = "".join(
        f'<tr><td class="text">{html.escape(name)}</td><td class="text">'
        f'{html.escape(f["modelIdentifier"])}</td><td class="text">{html.escape(f["guid"])}</td>'
        f'<td class="text">{html.escape(str(f["generationTool"]))}</td><td class="text">'
        f"{html.escape(json.dumps(f['parameters']))}</td></tr>"
        for name, f in first["fmus"].items()
    )
    return (
        f"<p>scenario file {html.escape(first['scenario_file'])} (SHA-256 "
        f"{first['scenario_sha256'][:16]}…), {first['algorithm']}, h = "
        f"{first['step_size']} s</p><table><tr><th>component</th><th>FMU</th><th>GUID</th>"
        f"<th>generated by</th><th>scenario parameters</th></tr>{rows}</table>"
    )


def _require_fmus(sets) -> None:
    """Every FMU the report's scenarios name is there (else the build hint, exit 2)."""
    from cosim.run.checks import model_variables

    for scenario in dict.fromkeys(s for s, _ in sets):
        sc = api.prepare(scenario)
        try:
            for comp in sc.components:
                model_variables(comp)  # a ResourceError names a missing one: run build.py
        finally:
            api.cleanup(sc)


def build(
    out: Path,
    log=None,
    sets=SETS,
    stop_token=None,
    campaign: Path | None = CAMPAIGN,
    finished: Sequence[Path] = (),
) -> Path:
    """Write the report into ``out``, a new folder or an earlier report's (its files
    replaced, nothing else touched); return ``out/index.html``.

    ``sets`` lists ``(scenario, controllers)`` to run; ``campaign`` (None: none) is swept
    into ``out/campaign`` and shown as a campaign section; ``finished`` names the folders
    of campaigns already run (``cosim sweep --out``), each shown as a section too (read
    first: a folder without a table fails before any run); ``log`` gets one line per run;
    ``stop_token`` stops the run under way (and the report) at its next step.
    """
    log = log or (lambda text: None)
    tables = [(Path(f), sweep.read_table(f)) for f in finished]
    _require_fmus(sets)  # a report of cells that all failed to find their FMUs says nothing
    held = f" (what {out} held stays)" if Path(out).exists() else ""  # a new one goes again
    with folders.owned(out, "report", _earlier_report) as out:
        for left in out.glob(f"{STAGING}*"):  # of a killed report: nobody else writes here
            shutil.rmtree(left, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(dir=out, prefix=STAGING))
        tmp.chmod(0o755)
        try:
            _build(tmp, log, sets, stop_token, campaign, tables)
        except CosimError:
            if stop_token:  # its runs' partial results were in the staging folder
                raise CosimError(f"report interrupted: nothing of it is written{held}") from None
            raise
        else:
            _move_into(tmp, out)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return out / "index.html"


#: The prefix of the staging folder inside the report's folder.
STAGING = ".report-"


def _earlier_report(folder: Path) -> bool:
    """Whether ``folder`` holds a report of an earlier version (its ``index.html``)."""
    return b"<title>auv-cosim report</title>" in (files.head(folder / "index.html") or b"")


def _move_into(tmp: Path, out: Path) -> None:
    """Move what the report wrote in ``tmp`` into ``out``, each replacing only its own
    name there (an earlier report's); ``index.html`` last, so that it never links to what
    is not there yet."""
    entries = sorted(tmp.iterdir(), key=lambda p: p.name == "index.html")
    try:
        for entry in entries:
            target = out / entry.name
            if target.is_dir() and not target.is_symlink():
                old = tmp / f".old-{entry.name}"
                target.rename(old)
                entry.rename(target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                if entry.is_dir() and (target.exists() or target.is_symlink()):
                    target.unlink()  # a file or link of the name the report writes
                os.replace(entry, target)
    except OSError as exc:
        raise CosimError(
            f"cannot move the report into {out}: {exc.strerror or exc} ({exc.filename}); "
            "run it again"
        ) from None


def _build(
    tmp: Path, log, sets, stop_token, campaign: Path | None, tables: Sequence[tuple]
) -> None:
    """Run everything and write the report's files into ``tmp``."""
    sections: list[str] = []
    found: dict[str, dict[str, dict[str, float]]] = {}
    total = sum(len(c) for _, c in sets)
    done = [0]

    def step(text: str) -> None:
        done[0] += 1
        log(f"[{done[0]}/{total}] {text}")

    for scenario, ctrls in sets:
        folder = tmp / scenario
        runs, failures, meta = _run_set(scenario, ctrls, folder, step, stop_token)
        options = api.metric_options(scenario)
        measured = {c: metrics(df, **options) for c, df in runs.items()}
        found.setdefault(scenario, {}).update(measured)
        title = f"{scenario}: {', '.join(ctrls)}"
        images = ""
        if runs:
            pngs = figures.all_figures(runs, folder / "-".join(ctrls)[:60], title)
            links = " ".join(
                f'<a href="{html.escape(p.relative_to(tmp).as_posix())}">{p.stem}.png</a>'
                for p in pngs
            )
            images = interactive.all_divs(runs, title) + (
                f'<p class="pngs">PNG (matplotlib): {links}</p>'
            )
        sections.append(
            f"<h2>{html.escape(title)}</h2>{_metrics_table(measured, failures)}"
            f"{images}{_provenance(meta)}"
        )
    log("real thrusters: 3 scenarios, 2 plants, 2 controllers")
    try:
        real_html = _real_table(
            claims.real_thrusters(tmp / "real-thrusters", stop_token=stop_token)
        )
    except Interrupted:
        raise
    except CosimError as exc:
        real_html = f'<p class="failed">real thrusters not measured: {html.escape(str(exc))}</p>'
    campaign_html = ""
    if campaign is not None:
        log(f"campaign {campaign.stem}")
        campaign_html = _campaign(campaign, tmp / "campaign", stop_token)
    campaign_html += "".join(
        _finished(folder, table, tmp / f"finished-{i}") for i, (folder, table) in enumerate(tables)
    )
    needed = {(c.scenario, ctrl) for c in claims.CLAIMS for ctrl in PAPER}
    if all(ctrl in found.get(s, {}) for s, ctrl in needed):
        claims_html = _claims_table(claims.evaluate(found))
    else:
        claims_html = '<p class="failed">claims not evaluated: a paper run failed</p>'
    page = (
        f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>auv-cosim report'
        f"</title><style>{CSS}</style>{pages.library()}</head><body>"
        "<h1>auv-cosim validation report</h1>"
        f"<p>auv-cosim {__version__}; Python {sys.version.split()[0]}. Marks: "
        "reproduced (both bounds of the paper met), direction only (hybrid at most half "
        "of backstepping, bounds not met), not reproduced. See docs/paper-claims.md."
        f"</p><h2>Claims of Section 5</h2>{claims_html}"
        "<h2>Real thrusters</h2><p>Thrust clipped to [-1, 1] on the paper's plant, and "
        "the realistic plant (limits, 0.2 s lag, mass x1.3, drag x1.5, 0.1 m/s current); "
        "bounds in docs/real-thrusters.md.</p>"
        f"{real_html}{campaign_html}{''.join(sections)}"
        f"{pages.SORT_JS}</body></html>\n"
    )
    write_text(tmp / "index.html", page)
