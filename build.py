"""Build the FMUs (the paper's five and the plant variants) into ``build/fmus/`` or ``--out``.

Each FMU bundles its wrapper script from ``fmus/``, a copy of the math package ``auv`` and
pythonfmu, so it runs without this repository. pythonfmu FMUs loaded into one process share
one interpreter and ``sys.modules`` (pythonfmu issue #228), so the bundled script and
package get module names unique to the FMU and to the code's content hash. The model
description is then completed with units (from the ``Var`` rows) and checked.

Usage: ``python build.py [--out DIR]``; a variant of one FMU (say, a plant with other
dynamics, importing ``auv`` like the scripts in ``fmus/``):
``python build.py --script my_plant.py --model-id AUVPlant --out variants/``
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import re
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent
PACKAGE = ROOT / "src" / "auv"
DEFAULT_OUT = ROOT / "build" / "fmus"

#: modelIdentifier -> wrapper script in fmus/
FMUS = {
    "ReferenceTrajectory": "reference_trajectory.py",
    "NeuroVelocityController": "neuro_velocity_controller.py",
    "AdaptiveSMC": "adaptive_smc.py",
    "ThrusterAllocation": "thruster_allocation.py",
    "AUVPlant": "auv_plant.py",
    "AUVPlantCurrent": "auv_plant_current.py",
    "AUVPlantCoupled": "auv_plant_coupled.py",
    "AUVPlantRealistic": "auv_plant_realistic.py",
}
IMPORT = re.compile(r"^(\s*)(from|import)\s+auv(?=[\s.])", re.MULTILINE)


def _package_files() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def content_hash(script: Path) -> str:
    """Hash of the wrapper, the bundled math package and pythonfmu's version."""
    import pythonfmu

    digest = hashlib.sha256(pythonfmu.__version__.encode())
    digest.update(script.read_bytes())
    for path in _package_files():
        digest.update(path.relative_to(PACKAGE).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def stage(model_id: str, script: Path, where: Path) -> tuple[Path, Path]:
    """Copy the wrapper and the package under unique module names into ``where``."""
    tag = content_hash(script)
    package_name = f"auv_{model_id.lower()}_{tag}"
    package_dir = where / package_name
    shutil.copytree(PACKAGE, package_dir, ignore=shutil.ignore_patterns("__pycache__"))
    source = IMPORT.sub(rf"\1\2 {package_name}", script.read_text())
    staged = where / f"{script.stem}_{tag}.py"
    staged.write_text(source)
    return staged, package_dir


def add_units(fmu: Path, variables, units: dict[str, dict[str, int]]) -> None:
    """Add ``<UnitDefinitions>`` and ``unit=`` on every Real variable of ``fmu``."""
    with zipfile.ZipFile(fmu) as archive:
        entries = {n: archive.read(n) for n in archive.namelist()}
    root = ET.fromstring(entries["modelDescription.xml"])
    by_name = {v.name: v for v in variables}
    used = sorted({v.unit for v in variables if v.type_name == "Real"})
    missing = [u for u in used if u not in units]
    if missing:
        raise SystemExit(f"build.py: unit(s) {', '.join(missing)} missing from auv.fmi.UNITS")
    definitions = ET.Element("UnitDefinitions")
    for name in used:
        unit = ET.SubElement(definitions, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in units[name].items()})
    children = list(root)
    position = next(i for i, c in enumerate(children) if c.tag != "CoSimulation")
    root.insert(position, definitions)
    for scalar in root.iter("ScalarVariable"):
        real = scalar.find("Real")
        if real is not None:
            var = by_name[scalar.get("name")]
            real.set("unit", var.unit)
            for bound in ("min", "max"):
                if getattr(var, bound) is not None:
                    real.set(bound, repr(float(getattr(var, bound))))
    ET.indent(root)
    entries["modelDescription.xml"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    tmp.replace(fmu)


def build_fmu(script: Path, model_id: str, out: Path) -> Path:
    """Build the FMU whose wrapper class ``model_id`` is in ``script`` into ``out``."""
    from pythonfmu import FmuBuilder

    if not FmuBuilder.has_binary():  # e.g. an FMU's bundled pythonfmu shadows the real one
        raise SystemExit(f"build.py: pythonfmu at {FmuBuilder.__module__} has no binaries; "
                         "build in a fresh process")
    with tempfile.TemporaryDirectory(prefix="auv-cosim-build-") as tmp:
        staged, package_dir = stage(model_id, script, Path(tmp))
        fmu = FmuBuilder.build_FMU(
            staged, dest=out / f"{model_id}.fmu", project_files=[package_dir],
            needsExecutionTool=False, canGetAndSetFMUstate=True, canSerializeFMUstate=True,
        )
    # The builder imported the staged script and its package copy to write the description.
    variables = getattr(sys.modules[staged.stem], model_id).VARIABLES
    units = sys.modules[f"{package_dir.name}.fmi"].UNITS
    add_units(Path(fmu), variables, units)
    return Path(fmu)


def interface_markdown() -> str:
    """Markdown tables of every FMU's variables, generated from the ``Var`` rows."""
    sys.path.insert(0, str(ROOT / "src"))
    lines = ["# FMU interfaces", "",
             "Generated by `python build.py --interface docs/interface.md` from the `Var` rows "
             "in `fmus/`; do not edit by hand.", ""]
    for model_id, script in FMUS.items():
        spec = importlib.util.spec_from_file_location(f"_doc_{script[:-3]}", ROOT / "fmus" / script)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        cls = getattr(module, model_id)
        lines += [f"## {model_id}", "", cls.__doc__.strip().splitlines()[0], "",
                  "| name | causality | type | unit | start | description |",
                  "|---|---|---|---|---|---|"]
        for v in cls.VARIABLES:
            start = str(v.start).lower() if isinstance(v.start, bool) else repr(v.start)
            lines.append(f"| `{v.name}` | {v.causality} | {v.type_name} | {v.unit} | "
                         f"{start} | {v.description} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"output folder (default {DEFAULT_OUT.relative_to(ROOT)})")
    parser.add_argument("--interface", type=Path, metavar="FILE",
                        help="write the variable tables (Markdown) to FILE and stop")
    parser.add_argument("--script", type=Path,
                        help="build only this wrapper script (e.g. a plant variant)")
    parser.add_argument("--model-id", help="class name in --script (its modelIdentifier)")
    args = parser.parse_args(argv)
    if args.interface:
        args.interface.write_text(interface_markdown())
        print(f"wrote {args.interface}")
        return 0
    if args.script or args.model_id:
        if not (args.script and args.model_id):
            parser.error("--script and --model-id go together")
        print(f"built {build_fmu(args.script.resolve(), args.model_id, args.out)}")
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    for model_id in FMUS:
        path = build_fmu(ROOT / "fmus" / FMUS[model_id], model_id, args.out)
        print(f"built {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
