"""Build the FMUs (the paper's five, the controller as one, the plant variants) into ``--out``.

``python -m cosim build`` (a command of the study's plugin) and ``python build.py`` (the
checkout's entry) run :func:`main`; it builds from the installed package (the wrappers
ship as ``auv_study/fmus``) as well as from a checkout (``fmus/``).

Each FMU bundles its wrapper script from ``fmus/``, the modules of the math (``auv``) and
the FMU kit (``auv_fmu``) it imports, directly or not, and pythonfmu, so it runs without
this repository. pythonfmu FMUs loaded into one process share one interpreter and
``sys.modules`` (pythonfmu issue #228), so the bundled script and packages get module names
unique to the FMU, its FMI version and the code's content hash. The model description is
then completed with units (from the ``Var`` rows) and checked, and ``contracts.json``
beside the FMUs records every FMU's variables and the roles (``auv_fmu.roles``): the file
``python -m cosim check`` reads, and the source of ``docs/interface.md`` and the roles
table of ``docs/contract.md``.

``--fmi-version 3`` builds the same wrappers as FMI 3.0 co-simulation FMUs with
pythonfmu3 (default folder ``build/fmus3``): the bundled copy of ``auv_fmu/target.py``
says 3, so the kit maps the same ``Var`` rows to pythonfmu3 (:mod:`auv_fmu.fmi3`).

Usage: ``python -m cosim build [--out DIR] [--fmi-version 2|3]`` (default: where the
engine looks, :func:`cosim.config.paths.fmu_dir`: ``$COSIM_FMU_DIR``, else ``build/fmus``
of the checkout or of the working folder; FMI 3.0: ``build/fmus3`` there); a variant of one
FMU (say, a plant with other dynamics, importing ``auv`` and ``auv_fmu`` like the scripts
in ``fmus/``): ``python -m cosim build --script my_plant.py --model-id AUVPlant --out
variants/``
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import importlib.util
import json
import os
import re
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import auv
from cosim.base import files
from cosim.base.errors import InputError
from cosim.config import paths

#: The folder holding the packages ``auv`` and ``auv_fmu``: the checkout's ``src/`` or
#: site-packages.
SOURCE = Path(auv.__file__).resolve().parents[1]
#: The source checkout this module runs from, if it does (its docs/ are refreshed by
#: ``--interface``).
CHECKOUT = Path(__file__).resolve().parents[2]
#: The packages an FMU may bundle (what its wrapper imports of them).
BUNDLED = ("auv", "auv_fmu")
#: The kit's module for each FMI version: an FMU bundles its own version's only.
FACES = {2: "auv_fmu.fmi2", 3: "auv_fmu.fmi3"}
#: The kit's module that says which FMI version it runs as, and its line in the source.
TARGET = SOURCE / "auv_fmu" / "target.py"
TARGET_LINE = "FMI_VERSION = 2"


def wrapper_folder() -> Path:
    """The wrapper scripts: inside the installed package, or the checkout's ``fmus/``."""
    packaged = Path(__file__).resolve().parent / "fmus"
    return packaged if packaged.is_dir() else CHECKOUT / "fmus"


def default_out(version: int) -> Path:
    """Where the FMUs of FMI ``version`` go unless told: FMI 2.0 where the engine looks for
    them (:func:`cosim.config.paths.fmu_dir`), FMI 3.0 in ``fmus3`` beside it (unless
    ``COSIM_FMU_DIR`` is set: ``build/fmus3`` of the checkout or working folder)."""
    if version == 2:
        return paths.fmu_dir()
    here = paths.CHECKOUT if (paths.CHECKOUT / "build.py").is_file() else Path()
    return here / "build" / "fmus3"


#: modelIdentifier -> wrapper script in fmus/
FMUS = {
    "ReferenceTrajectory": "reference_trajectory.py",
    "NeuroVelocityController": "neuro_velocity_controller.py",
    "AdaptiveSMC": "adaptive_smc.py",
    "ThrusterAllocation": "thruster_allocation.py",
    "AUVController": "auv_controller.py",
    "ThrusterHealth": "thruster_health.py",
    "AUVPlant": "auv_plant.py",
    "AUVPlantCurrent": "auv_plant_current.py",
    "AUVPlantCoupled": "auv_plant_coupled.py",
    "AUVPlantRealistic": "auv_plant_realistic.py",
}
IMPORT = re.compile(rf"^(\s*)(from|import)\s+({'|'.join(BUNDLED)})(?=[\s.])", re.MULTILINE)


def _module_file(name: str) -> Path | None:
    """The source file of module ``name`` of a bundled package, if it is one."""
    if name.split(".")[0] not in BUNDLED:
        return None
    base = SOURCE.joinpath(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imports(path: Path, module: str) -> set[str]:
    """The modules of the bundled packages that the file ``path`` (module ``module``)
    imports, absolutely or relatively."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return {name for name in found if _module_file(name) is not None}


def bundled_files(script: Path, version: int = 2) -> list[Path]:
    """The files of ``auv`` and ``auv_fmu`` the wrapper needs for FMI ``version``: what it
    imports, what those import (but the other version's face), and each package's
    ``__init__``, sorted."""
    todo = sorted(_imports(script, "__wrapper__"))
    seen: set[str] = {face for v, face in FACES.items() if v != version}
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        parts = name.split(".")
        parents = [".".join(parts[:i]) for i in range(1, len(parts))]
        todo += [p for p in parents if p not in seen]
        todo += sorted(_imports(_file_of(name), name) - seen)
    other = {face for v, face in FACES.items() if v != version}
    return sorted({_file_of(n) for n in seen - other})


def _file_of(name: str) -> Path:
    """The source file of the bundled module ``name`` (one :func:`_imports` found)."""
    path = _module_file(name)
    if path is None:
        raise SystemExit(f"build: module {name} is not in {SOURCE}")
    return path


def _builder(version: int):
    """pythonfmu (FMI 2.0) or pythonfmu3 (FMI 3.0)."""
    return importlib.import_module("pythonfmu" if version == 2 else "pythonfmu3")


def content_hash(script: Path, version: int = 2) -> str:
    """Hash of the wrapper, the modules it bundles, the FMI version and its builder's
    version: an FMI 2.0 and an FMI 3.0 build of one wrapper never share module names."""
    builder = _builder(version)
    digest = hashlib.sha256(f"{builder.__name__} {builder.__version__} {version}".encode())
    digest.update(script.read_bytes())
    for path in bundled_files(script, version):
        digest.update(path.relative_to(SOURCE).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def stage(model_id: str, script: Path, where: Path, version: int = 2) -> tuple[Path, Path]:
    """Copy the wrapper and the modules it needs, under one package whose name is unique to
    the FMU, its FMI version and its content, into ``where``; imports of them are rewritten
    to match. For FMI 3.0 the copy of ``auv_fmu/target.py`` says 3, and the script ends
    with the line by which pythonfmu3 finds the FMU's class."""
    tag = content_hash(script, version)
    package_name = f"auv_{model_id.lower()}_{tag}"
    package_dir = where / package_name
    package_dir.mkdir()
    (package_dir / "__init__.py").write_text("")
    for path in bundled_files(script, version):
        target = package_dir / path.relative_to(SOURCE)
        target.parent.mkdir(parents=True, exist_ok=True)
        text = IMPORT.sub(rf"\1\2 {package_name}.\3", path.read_text())
        if path == TARGET:
            assert text.count(TARGET_LINE) == 1, f"{TARGET} must hold {TARGET_LINE!r} once"
            text = text.replace(TARGET_LINE, f"FMI_VERSION = {version}")
        target.write_text(text)
    source = IMPORT.sub(rf"\1\2 {package_name}.\3", script.read_text())
    if version == 3:
        source += fmi3_entry(model_id)
    staged = where / f"{script.stem}_{tag}.py"
    staged.write_text(source)
    return staged, package_dir


def fmi3_entry(model_id: str) -> str:
    """What an FMI 3.0 wrapper ends with: pythonfmu3 takes the FMU's class from the first
    line ``class NAME(... Fmi3Slave ...):`` of the script, so the class is declared again
    under its own name with that base named (it has it already: the MRO is unchanged)."""
    return (
        "\n\n# Added by build.py: pythonfmu3 finds the FMU's class by this line.\n"
        "from pythonfmu3 import Fmi3Slave  # noqa: E402\n\n\n"
        f"class {model_id}({model_id}, Fmi3Slave):\n"
        f"    __doc__ = {model_id}.__doc__\n"
    )


def add_units(fmu: Path, variables, units: dict[str, dict[str, int]]) -> None:
    """Add ``<UnitDefinitions>`` and ``unit=`` on every Real variable of ``fmu``, with its
    bounds and its start value in full (shortest round-trip) precision."""
    with zipfile.ZipFile(fmu) as archive:
        entries = {n: archive.read(n) for n in archive.namelist()}
    root = ET.fromstring(entries["modelDescription.xml"])
    by_name = {v.name: v for v in variables}
    used = sorted({v.unit for v in variables if v.type_name == "Real"})
    missing = [u for u in used if u not in units]
    if missing:
        raise SystemExit(
            f"build: unit(s) {', '.join(missing)} missing from auv_fmu.variables.UNITS"
        )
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
            if real.get("start") is not None:  # pythonfmu writes 15 digits: write them all
                real.set("start", repr(float(var.start)))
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


def build_fmu(script: Path, model_id: str, out: Path, version: int = 2) -> Path:
    """Build the FMU whose wrapper class ``model_id`` is in ``script`` into ``out``, for
    FMI ``version`` (2 or 3). It is made whole in a private folder of ``out`` and renamed
    into place: a killed build or a second one at once never leaves a partial FMU."""
    private = Path(tempfile.mkdtemp(prefix=".build-", dir=out))
    try:
        built = _build_into(script, model_id, private, version)
        return built.replace(out / built.name)
    finally:
        shutil.rmtree(private, ignore_errors=True)


def _build_into(script: Path, model_id: str, out: Path, version: int) -> Path:
    """:func:`build_fmu` into the folder ``out`` (the caller's own)."""
    builder = _builder(version)
    FmuBuilder = builder.FmuBuilder  # noqa: N806 (the builders' class)
    if not FmuBuilder.has_binary():  # e.g. an FMU's bundled pythonfmu shadows the real one
        raise SystemExit(
            f"build: {builder.__name__} at {FmuBuilder.__module__} has no binaries; "
            "build in a fresh process"
        )
    with tempfile.TemporaryDirectory(prefix="auv-cosim-build-") as tmp:
        staged, package_dir = stage(model_id, script, Path(tmp), version)
        if version == 3:
            fmu = FmuBuilder.build_FMU(
                staged,
                dest=out,
                project_files=[package_dir],
                needsExecutionTool=False,
                canHandleVariableCommunicationStepSize=True,
                canGetAndSetFMUState=True,
                canSerializeFMUState=True,
            )
            return check_fmi3(Path(fmu))
        fmu = FmuBuilder.build_FMU(
            staged,
            dest=out / f"{model_id}.fmu",
            project_files=[package_dir],
            needsExecutionTool=False,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
    # The builder imported the staged script and its package copy to write the description.
    variables = getattr(sys.modules[staged.stem], model_id).VARIABLES
    units = sys.modules[f"{package_dir.name}.auv_fmu.slave"].UNITS
    add_units(Path(fmu), variables, units)
    return Path(fmu)


def check_fmi3(fmu: Path) -> Path:
    """``fmu``, once its model description says FMI 3.0 co-simulation with state."""
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    cs = root.find("CoSimulation")
    if root.get("fmiVersion") != "3.0" or cs is None or cs.get("canGetAndSetFMUState") != "true":
        raise SystemExit(f"build: {fmu} is not the FMI 3.0 co-simulation FMU expected")
    return fmu


def _wrapper_class(model_id: str, script: Path):
    """The wrapper class ``model_id`` of ``script``, imported with the packages of
    :data:`SOURCE`."""
    if str(SOURCE) not in sys.path:
        sys.path.insert(0, str(SOURCE))
    spec = importlib.util.spec_from_file_location(f"_contract_{script.stem}", script)
    if spec is None or spec.loader is None:
        raise InputError(f"{script}: not a Python module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, model_id)


def _variable(v) -> dict:
    row = {
        "name": v.name,
        "causality": v.causality,
        "type": v.type_name,
        "unit": v.unit,
        "start": v.start,
        "description": v.description,
    }
    row.update({b: getattr(v, b) for b in ("min", "max") if getattr(v, b) is not None})
    return row


def contract(scripts: dict[str, Path] | None = None) -> dict:
    """Every FMU's variables (from its ``Var`` rows) and the roles, as one JSON document."""
    from auv_fmu.roles import ROLES

    scripts = scripts or {m: wrapper_folder() / s for m, s in FMUS.items()}
    fmus = {}
    for model_id, script in scripts.items():
        cls = _wrapper_class(model_id, script)
        fmus[model_id] = {
            "summary": cls.__doc__.strip().splitlines()[0],
            "variables": [_variable(v) for v in cls.VARIABLES],
        }
    roles = {}
    for role in ROLES:
        if role.model not in fmus:
            continue
        by_name = {v["name"]: v for v in fmus[role.model]["variables"]}
        missing = [n for n in (*role.required, *role.optional) if n not in by_name]
        if missing:
            raise SystemExit(f"build: role {role.name}: {role.model} has no {missing[0]}")
        roles[role.name] = {
            "model": role.model,
            **{
                kind: {n: [by_name[n]["causality"], by_name[n]["type"]] for n in names}
                for kind, names in (("required", role.required), ("optional", role.optional))
            },
        }
    from cosim.fmi.contracts import FORMAT

    return {"format": FORMAT, "fmus": fmus, "roles": roles}


def write_contract(out: Path, document: dict) -> Path:
    """Write ``contracts.json`` into ``out`` atomically (a temporary file of its own, so two
    builds at once never write into one)."""
    handle, name = tempfile.mkstemp(prefix=".contracts-", suffix=".tmp", dir=out)
    with os.fdopen(handle, "w") as tmp:
        tmp.write(json.dumps(document, indent=1) + "\n")
    return Path(name).replace(out / "contracts.json")


def interface_markdown(document: dict | None = None) -> str:
    """Markdown tables of every FMU's variables, from the contract."""
    document = document or contract()
    lines = [
        "# FMU interfaces",
        "",
        "Generated by `python build.py --interface docs/interface.md` from the `Var` rows "
        "in `fmus/` (the same data as `contracts.json` beside the built FMUs); do not edit "
        "by hand.",
        "",
    ]
    for model_id, fmu in document["fmus"].items():
        lines += [
            f"## {model_id}",
            "",
            fmu["summary"],
            "",
            "| name | causality | type | unit | start | description |",
            "|---|---|---|---|---|---|",
        ]
        for v in fmu["variables"]:
            start = str(v["start"]).lower() if isinstance(v["start"], bool) else repr(v["start"])
            unit = v["unit"] if v["type"] == "Real" else ""
            lines.append(
                f"| `{v['name']}` | {v['causality']} | {v['type']} | {unit} | "
                f"{start} | {v['description']} |"
            )
        lines.append("")
    roles = document["roles"]
    lines += [
        "## Roles",
        "",
        "What any FMU must have to play each role (`python -m cosim check FMU --role "
        "ROLE`); optional inputs may be missing (left unconnected).",
        "",
        "| role | built FMU | required | optional |",
        "|---|---|---|---|",
    ]
    for name, role in roles.items():
        required = " ".join(f"`{n}`" for n in role["required"])
        optional = " ".join(f"`{n}`" for n in role["optional"]) or "–"
        lines.append(f"| `{name}` | `{role['model']}` | {required} | {optional} |")
    lines.append("")
    return "\n".join(lines)


ROLES_START = "<!-- roles-table:start -->"
ROLES_END = "<!-- roles-table:end -->"


def roles_table(document: dict | None = None) -> str:
    """The roles table of docs/contract.md: each role's FMU, inputs, outputs and parameters
    (``?``: an optional input)."""
    document = document or contract()
    lines = [
        ROLES_START,
        "| modelIdentifier (role) | inputs (`?`: optional) | outputs | parameters (at least) |",
        "|---|---|---|---|",
    ]
    for name, role in document["roles"].items():
        by_name = {v["name"]: v for v in document["fmus"][role["model"]]["variables"]}
        cells = []
        for causality in ("input", "output", "parameter"):
            names = [
                n
                for n in (*role["required"], *role["optional"])
                if by_name[n]["causality"] == causality
            ]
            cells.append(
                " ".join(f"`{n}`" + ("?" if n in role["optional"] else "") for n in names) or "–"
            )
        lines.append(f"| `{role['model']}` ({name}) | " + " | ".join(cells) + " |")
    lines.append(ROLES_END)
    return "\n".join(lines)


DOCS = CHECKOUT / "docs"
README = CHECKOUT / "README.md"
DROP_IN = DOCS / "drop-in.md"
DROP_IN_START = "<!-- controller-table:start -->"
DROP_IN_END = "<!-- controller-table:end -->"
#: The FMU the drop-in documentation leads with.
DROP_IN_MODEL = "AUVController"


def controller_table(document: dict | None = None) -> str:
    """The one table of :data:`DROP_IN_MODEL`'s variables: inputs, outputs, parameters."""
    document = document or contract()
    variables = document["fmus"][DROP_IN_MODEL]["variables"]
    lines = [
        DROP_IN_START,
        "| name | causality | unit | start | description |",
        "|---|---|---|---|---|",
    ]
    for causality in ("input", "output", "parameter"):
        for v in (v for v in variables if v["causality"] == causality):
            start = str(v["start"]).lower() if isinstance(v["start"], bool) else repr(v["start"])
            unit = v["unit"] if v["type"] == "Real" else ""
            lines.append(f"| `{v['name']}` | {causality} | {unit} | {start} | {v['description']} |")
    lines.append(DROP_IN_END)
    return "\n".join(lines)


def _refresh(path: Path, start: str, end: str, block: str) -> None:
    """Replace the text from ``start`` to ``end`` in ``path`` by ``block``."""
    text = path.read_text()
    first, last = text.index(start), text.index(end) + len(end)
    path.write_text(text[:first] + block + text[last:])


def configure(parser: argparse.ArgumentParser) -> None:
    """The build's arguments."""
    parser.add_argument(
        "--out",
        type=Path,
        help="output folder (default: where the engine looks for FMUs, $COSIM_FMU_DIR if set, "
        "else build/fmus; FMI 3.0: build/fmus3)",
    )
    parser.add_argument(
        "--fmi-version",
        type=int,
        choices=(2, 3),
        default=2,
        help="FMI 2.0 (pythonfmu, the default) or 3.0 co-simulation FMUs (pythonfmu3)",
    )
    parser.add_argument(
        "--interface",
        type=Path,
        metavar="FILE",
        help="write the variable tables (Markdown) to FILE, refresh the roles table of "
        "docs/contract.md, the controller's table in docs/drop-in.md and the commands of "
        "README.md (a checkout's), and stop",
    )
    parser.add_argument(
        "--script", type=Path, help="build only this wrapper script (e.g. a plant variant)"
    )
    parser.add_argument("--model-id", help="class name in --script (its modelIdentifier)")


def run(args: argparse.Namespace) -> int:
    """Build what ``args`` ask for (exit status); bad input is an :class:`InputError`."""
    out = args.out if args.out is not None else default_out(args.fmi_version)
    if args.interface:
        if not DROP_IN.is_file():
            raise InputError("--interface refreshes a source checkout's docs/: run it in one")
        document = contract()
        args.interface.write_text(interface_markdown(document))
        roles = DOCS / "contract.md"
        _refresh(roles, ROLES_START, ROLES_END, roles_table(document))
        _refresh(DROP_IN, DROP_IN_START, DROP_IN_END, controller_table(document))
        from cosim.cli.program import COMMANDS_END, COMMANDS_START, command_table

        _refresh(README, COMMANDS_START, COMMANDS_END, command_table())
        print(
            f"wrote {args.interface}, the roles table of {roles}, the table of {DROP_IN} and "
            f"the commands of {README}"
        )
        return 0
    if args.script or args.model_id:
        if not (args.script and args.model_id):
            raise InputError("--script and --model-id go together")
        _has_class(args.script, args.model_id)
        built = build_fmu(args.script.resolve(), args.model_id, _folder(out), args.fmi_version)
        print(f"built {built}")
        return 0
    _folder(out)
    for model_id in FMUS:
        path = build_fmu(wrapper_folder() / FMUS[model_id], model_id, out, args.fmi_version)
        print(f"built {path}")
    print(f"wrote {write_contract(out, contract())}")
    return 0


def _folder(out: Path) -> Path:
    """``--out``, made if missing; a file there is bad input."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: not a folder")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _has_class(script: Path, model_id: str) -> None:
    """``--script`` is a Python file that defines the class ``--model-id`` (read, not run)."""
    if not script.is_file():
        raise InputError(f"--script {script}: no such file")
    source = files.read_text(script, "text", "--script")
    try:
        tree = ast.parse(source, str(script))
    except SyntaxError as exc:
        raise InputError(f"--script {script}: not Python: {exc.msg} (line {exc.lineno})") from None
    classes = sorted(n.name for n in tree.body if isinstance(n, ast.ClassDef))
    if model_id not in classes:
        raise InputError(
            f"--script {script} has no class {model_id!r} (it has: {', '.join(classes) or 'none'})"
        )


def main(argv: list[str] | None = None) -> int:
    """``python build.py``: the build's arguments, run; bad input is one line and exit 2."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    configure(parser)
    try:
        return run(parser.parse_args(argv))
    except InputError as exc:
        print(f"build: {exc}", file=sys.stderr)
        return 2
