"""Export a scenario for other tools: an SSP 1.0 archive or an OSP folder (:mod:`cosim.config.ssp`
writes the system structure and reads archives back)."""

from __future__ import annotations

import contextlib
import os
import shutil
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from cosim import api
from cosim.base import files, scratch
from cosim.base.errors import InputError
from cosim.config.names import theirs
from cosim.config.options import RunOptions, merged
from cosim.config.parameters import ParameterValue, ssv_bytes, typed_text
from cosim.config.scenario import Scenario
from cosim.fmi import fingerprint
from cosim.fmi.fmu_files import model_description, runs_exchanged
from cosim.interop.ssp_writer import (
    PARAMETER_SET,
    applied_parameters,
    parameter_file,
    system_structure,
)
from cosim.run import results
from cosim.run.checks import check_parameters


@contextlib.contextmanager
def _prepared(scenario, options: RunOptions, warnings: list[str] | None) -> Iterator[Scenario]:
    """The scenario with the run options applied and checked against its FMUs as a run
    would be (its warnings appended to ``warnings``); an archive's extraction removed after."""
    sc = api.prepare(scenario, options)
    try:
        found = check_parameters(sc)
        if warnings is not None:
            warnings.extend(found)
        _distinct_files(sc)
        if sc.inputs:
            raise InputError(
                f"scenario {sc.name} drives inputs from tables ("
                + ", ".join(t.source for t in sc.inputs)
                + "): SSP and OSP archives carry no input tables here; export the scenario "
                "without its [[inputs]] and give them with run --input"
            )
        yield sc
    finally:
        api.cleanup(sc)


def export_ssp(
    scenario,
    out: Path,
    warnings: list[str] | None = None,
    options: RunOptions | None = None,
    **keywords: Any,
) -> Path:
    """Write ``out`` (an .ssp archive) for the scenario with the run ``options`` applied;
    what a run would warn about goes to ``warnings``."""
    with _prepared(scenario, merged(options, keywords), warnings) as sc:
        api.refuse_overwriting([Path(out)], sc)
        if sc.events and warnings is not None:
            warnings.append(
                f"warning: the {len(sc.events)} events go into a com.auv-cosim annotation of "
                "the SSD: this engine runs them, other SSP tools ignore them"
            )
        return _write_ssp(sc, Path(out))


def _write_ssp(sc: Scenario, out: Path) -> Path:
    results.check_writable(out)
    if not out.name or out.name in (".", ".."):
        raise InputError(f"output {out} must name a file")
    if out.suffix.lower() != ".ssp":
        raise InputError(f"output {out}: an SSP archive is a .ssp file; give a .ssp name")
    applied = applied_parameters(sc)
    carried = _carried_files(applied)
    xml = ET.tostring(
        system_structure(sc, applied, tuple(carried)), encoding="UTF-8", xml_declaration=True
    )
    lock, tmp = scratch.TargetLock(out), None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        _acquire(lock, out)
        fd, tmp = scratch.temporary_file(out)
        with (
            os.fdopen(fd, "wb") as handle,
            zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED) as archive,
        ):
            archive.writestr("SystemStructure.ssd", xml)
            for fmu in dict.fromkeys(c.fmu for c in sc.components):
                archive.write(fmu, f"resources/{fmu.name}")
            for name, source in dict(carried.values()).items():
                archive.write(source, name)
            for name, values in applied.items():
                if values:
                    archive.writestr(
                        parameter_file(name),
                        ssv_bytes(values, PARAMETER_SET, f"parameters of {name} as applied"),
                    )
        tmp.chmod(0o644)
        tmp.replace(out)
    except OSError as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):  # a read-only folder, say: nothing was made
                tmp.unlink(missing_ok=True)
        raise InputError(f"cannot write {out}: {exc.strerror or exc}") from None
    finally:
        lock.release()
    return out


def _carried_files(
    applied: dict[str, dict[str, ParameterValue]],
) -> dict[tuple[str, str], tuple[str, Path]]:
    """The string parameters that name a file here: each goes into the archive, under
    ``resources/files/`` by content, and its value becomes that name (``applied`` is
    changed in place). Returns (component, parameter) -> (name in the archive, file)."""
    carried = {}
    for component, values in applied.items():
        for parameter, source in fingerprint.named_files(values):
            digest = files.digest(source)[:16]
            name = f"resources/files/{digest}-{source.name}"
            carried[component, parameter] = (name, source)
            values[parameter] = name
    return carried


def _acquire(lock: scratch.TargetLock, out: Path) -> None:
    try:
        lock.acquire()
    except BlockingIOError:
        raise InputError(f"output {out} is being written by another export") from None


def _distinct_files(sc: Scenario) -> None:
    """The exports name each FMU by its file name: two different files of one name would
    overwrite each other."""
    by_name: dict[str, Path] = {}
    for comp in sc.components:
        other = by_name.setdefault(comp.fmu.name, comp.fmu)
        if other.resolve() != comp.fmu.resolve():
            raise InputError(
                f"FMUs {other} and {comp.fmu} have the same file name: an export "
                "names FMUs by file name; rename one of them"
            )


def export_osp(
    scenario,
    out: Path,
    warnings: list[str] | None = None,
    options: RunOptions | None = None,
    **keywords: Any,
) -> Path:
    """Write folder ``out`` with the FMUs and an ``OspSystemStructure.xml``; what a run would
    warn about goes to ``warnings``."""
    with _prepared(scenario, merged(options, keywords), warnings) as sc:
        if sc.events and warnings is not None:
            warnings.append(
                f"warning: the {len(sc.events)} events are not exported: an "
                "OspSystemStructure has no place for them"
            )
        fmi3 = [f"{c.name} ({c.fmu.name})" for c in sc.components if _fmi3(c.fmu)]
        if fmi3 and warnings is not None:
            warnings.append(
                f"warning: {', '.join(fmi3)} {'is' if len(fmi3) == 1 else 'are'} FMI 3.0: "
                "libcosim, which reads OspSystemStructure.xml, runs FMI 1.0 and 2.0 FMUs only"
            )
        exchange = [
            f"{c.name} ({c.fmu.name})" for c in sc.components if runs_exchanged(c.fmu, c.interface)
        ]
        if exchange and warnings is not None:
            warnings.append(
                f"warning: {', '.join(exchange)} {'runs' if len(exchange) == 1 else 'run'} as "
                "Model Exchange here: libcosim runs co-simulation FMUs only"
            )
        named = [f"{c}.{p}" for c, p in _carried_files(applied_parameters(sc))]
        if named and warnings is not None:
            warnings.append(
                f"warning: {', '.join(named)} name files: the OSP structure keeps their paths "
                "on this machine (an SSP archive carries them: export-ssp)"
            )
        out = Path(out)
        if out.exists() and not out.is_dir():
            raise InputError(f"output {out} is a file, not a folder")
        written = [out / "OspSystemStructure.xml", *(out / c.fmu.name for c in sc.components)]
        api.refuse_overwriting([w for w in written if w.resolve() != _fmu_of(sc, w)], sc)
        xml = ET.tostring(
            _osp_structure(sc, applied_parameters(sc)), encoding="UTF-8", xml_declaration=True
        )
        files = {fmu.name: fmu for fmu in dict.fromkeys(c.fmu for c in sc.components)}
        _write_folder(out, files, {"OspSystemStructure.xml": xml})
        return out / "OspSystemStructure.xml"


def _fmu_of(sc: Scenario, target: Path) -> Path | None:
    """The FMU a copy to ``target`` would be (an export into the FMUs' own folder copies
    each onto itself, which _write_folder does whole): its resolved path, else None."""
    for comp in sc.components:
        if comp.fmu.name == target.name:
            return comp.fmu.resolve()
    return None


def _fmi3(fmu: Path) -> bool:
    return model_description(fmu).fmiVersion != "2.0"


def _write_folder(out: Path, copies: dict[str, Path], texts: dict[str, bytes]) -> None:
    """Put files into folder ``out`` whole or not at all: each is written beside its target
    first, and renamed into place only when all are written."""
    out_made = not out.exists()
    written: list[tuple[Path, Path]] = []
    lock = scratch.TargetLock(out / "OspSystemStructure.xml")  # one export at a time here
    try:
        out.mkdir(parents=True, exist_ok=True)
        _acquire(lock, out)
        for name, source in copies.items():
            fd, tmp = scratch.temporary_file(out / name)
            written.append((tmp, out / name))
            with os.fdopen(fd, "wb") as handle, open(source, "rb") as src:
                shutil.copyfileobj(src, handle)
        for name, data in texts.items():
            fd, tmp = scratch.temporary_file(out / name)
            written.append((tmp, out / name))
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
        for tmp, target in written:
            tmp.chmod(0o644)
            tmp.replace(target)
    except OSError as exc:
        for tmp, _ in written:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
        if out_made:
            shutil.rmtree(out, ignore_errors=True)
        raise InputError(f"cannot write {out}: {exc.strerror or exc}") from None
    finally:
        lock.release()


def _osp_structure(sc: Scenario, applied: dict[str, dict[str, ParameterValue]]) -> ET.Element:
    root = ET.Element(
        "OspSystemStructure",
        {"xmlns": "http://opensimulationplatform.com/MSMI/OSPSystemStructure", "version": "0.1"},
    )
    ET.SubElement(root, "StartTime").text = repr(sc.start_time)
    ET.SubElement(root, "BaseStepSize").text = repr(sc.step_size)
    ET.SubElement(root, "Algorithm").text = "fixedStep"
    simulators = ET.SubElement(root, "Simulators")
    for comp in sc.components:
        sim = ET.SubElement(
            simulators,
            "Simulator",
            name=comp.name,
            source=comp.fmu.name,
            stepSize=repr(sc.step_size),
        )
        if applied[comp.name]:  # under the FMU's own names (applied_parameters)
            values = ET.SubElement(sim, "InitialValues")
            for name, value in applied[comp.name].items():
                kind, text = typed_text(value)
                init = ET.SubElement(values, "InitialValue", variable=name)
                ET.SubElement(init, kind, value=text)
    connections = ET.SubElement(root, "Connections")
    by_name = {comp.name: comp for comp in sc.components}
    for c in sc.connections:  # the FMUs' own names: libcosim reads them
        conn = ET.SubElement(connections, "VariableConnection")
        source, target = by_name[c.source], by_name[c.target]
        ET.SubElement(conn, "Variable", simulator=c.source, name=theirs(source.names, c.source_var))
        ET.SubElement(conn, "Variable", simulator=c.target, name=theirs(target.names, c.target_var))
    ET.indent(root)
    return root
