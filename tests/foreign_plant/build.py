"""Build the foreign plant: a C FMU of the paper's AUV with Modelica-style names.

    python tests/foreign_plant/build.py OUT_DIR [--fmi-version 3] [--co-simulation]

It stands for the plants users bring: written in C (``model.c``, on the framework of the
Modelica Reference FMUs in ``framework/``), Model Exchange only (``--co-simulation`` adds
that interface too, the framework's forward Euler at 0.1 ms), named as a Modelica tool
names things: ``eta[1..4]``, ``nu[1..3]``, ``cmd[1..4]``, ``tau_ext[1..3]``,
``eta_start[1..4]``, ``nu_start[1..3]``, ``hull.*``, ``thrusters.*``. Its variables are
declared once, in :data:`VARIABLES`; ``variables.h`` (value references and start values)
and the model description of either FMI version are written from it. Needs gcc.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

HERE = Path(__file__).resolve().parent
MODEL = "AUV4DOF"
TOKEN = "{6d2f3c1e-4b7a-4e0a-9c55-2a1f0b9e4d17}"
FIXED_SOLVER_STEP = 1e-4  # the framework's co-simulation: forward Euler in steps of this


@dataclass(frozen=True)
class Variable:
    name: str
    causality: str  # output, local, input, parameter
    unit: str = ""
    start: float | bool | None = None
    description: str = ""
    derivative_of: str | None = None
    type: str = "Real"


def _indexed(base: str, n: int, causality: str, unit: str, starts, text: str) -> list[Variable]:
    return [
        Variable(f"{base}[{i + 1}]", causality, unit, starts[i], text.format(i=i + 1))
        for i in range(n)
    ]


ETA_UNITS, NU_UNITS = ("m", "m", "m", "rad"), ("m/s", "m/s", "rad/s")
#: Table 1 of the paper and the project's thruster constants (docs/paper-notes.md), typed in
#: again as the author of a foreign plant would.
HULL = {"M": (80.0, 133.0, 112.0), "D": (15.0, 12.0, 48.0), "Dq": (15.0, 12.0, 48.0)}

VARIABLES: tuple[Variable, ...] = (
    *[Variable(f"eta[{i + 1}]", "output", ETA_UNITS[i], None, "pose x y z psi") for i in range(4)],
    *[Variable(f"nu[{i + 1}]", "output", NU_UNITS[i], None, "velocity u w r") for i in range(3)],
    *[Variable(f"der(eta[{i + 1}])", "local", "", None, "", f"eta[{i + 1}]") for i in range(4)],
    *[Variable(f"der(nu[{i + 1}])", "local", "", None, "", f"nu[{i + 1}]") for i in range(3)],
    *_indexed("cmd", 4, "input", "1", (0.0,) * 4, "normalized command of thruster {i}"),
    *_indexed("tau_ext", 3, "input", "", (0.0,) * 3, "external force or moment {i}"),
    *_indexed("eta_start", 4, "parameter", "", (0.0,) * 4, "initial pose {i}"),
    *_indexed("nu_start", 3, "parameter", "", (0.0,) * 3, "initial velocity {i}"),
    *_indexed("hull.M", 3, "parameter", "", HULL["M"], "inertia incl. added mass {i}"),
    *_indexed("hull.D", 3, "parameter", "", HULL["D"], "linear drag {i}"),
    *_indexed("hull.Dq", 3, "parameter", "", HULL["Dq"], "quadratic drag {i}"),
    Variable("thrusters.K", "parameter", "1", 1.0, "thrust delivered per unit force"),
    Variable("thrusters.arm", "parameter", "m", 0.3, "yaw arm of the horizontal thrusters"),
    Variable("thrusters.Tmax", "parameter", "N", 120.0, "maximum force of one thruster"),
    Variable(
        "thrusters.saturate", "parameter", "", False, "clip commands to [-1, 1]", None, "Boolean"
    ),
)
REALS = [v for v in VARIABLES if v.type == "Real"]


def _c_name(name: str) -> str:
    return "vr_" + "".join(c if c.isalnum() else "_" for c in name).strip("_").replace("__", "_")


def variables_h() -> str:
    """The value references (the variable's position) and start values, for model.c."""
    refs = ",\n    ".join(f"{_c_name(v.name)} = {i}" for i, v in enumerate(VARIABLES))
    starts = ", ".join(repr(float(v.start or 0.0)) for v in REALS)
    saturate = next(v for v in VARIABLES if v.type == "Boolean")
    return (
        "/* written by tests/foreign_plant/build.py from its VARIABLES: do not edit */\n"
        f"typedef enum {{\n    {refs}\n}} ValueReference;\n"
        f"#define N_REAL {len(REALS)}\n"
        f"static const double REAL_START[N_REAL] = {{{starts}}};\n"
        f"#define SATURATE_START {'true' if saturate.start else 'false'}\n"
    )


def config_h(co_simulation: bool) -> str:
    return "\n".join(
        [
            "#ifndef config_h",
            "#define config_h",
            "#include <stdbool.h>",
            f"#define MODEL_IDENTIFIER {MODEL}",
            f'#define INSTANTIATION_TOKEN "{TOKEN}"',
            "#define MODEL_EXCHANGE",
            "#define CO_SIMULATION" if co_simulation else "",
            "#define MAX_CONTINUOUS_STATES 7",
            "#define SET_FLOAT64",
            "#define GET_BOOLEAN",
            "#define SET_BOOLEAN",
            f"#define FIXED_SOLVER_STEP {FIXED_SOLVER_STEP!r}",
            "#define DEFAULT_STOP_TIME 60",
            '#include "variables.h"',
            "typedef struct { double real[N_REAL]; bool saturate; } ModelData;",
            "#endif",
            "",
        ]
    )


def _attrs(v: Variable, version: str) -> str:
    variability = "fixed" if v.causality == "parameter" else "continuous"
    parts = {"name": v.name, "valueReference": str(VARIABLES.index(v))}
    parts["causality"] = v.causality
    parts["variability"] = variability
    if v.causality in ("output", "local") and v.name != "time":
        parts["initial"] = "calculated"
    if v.description:
        parts["description"] = v.description
    return " ".join(f"{k}={quoteattr(val)}" for k, val in parts.items())


def _start(v: Variable) -> str:
    if v.start is None:
        return ""
    return f' start="{str(v.start).lower()}"' if v.type == "Boolean" else f' start="{v.start!r}"'


def model_description(version: str, co_simulation: bool) -> str:
    """The model description of FMI ``version`` ("2.0" or "3.0")."""
    states = [v for v in VARIABLES if v.derivative_of]
    outputs = [v for v in VARIABLES if v.causality == "output"]
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    token = "guid" if version == "2.0" else "instantiationToken"
    lines.append(
        f'<fmiModelDescription fmiVersion="{version}" modelName="{MODEL}" {token}="{TOKEN}" '
        'generationTool="hand-written C (auv-cosim tests/foreign_plant)" '
        'variableNamingConvention="structured"'
        + (' numberOfEventIndicators="0">' if version == "2.0" else ">")
    )
    lines.append(f'  <ModelExchange modelIdentifier="{MODEL}"/>')
    if co_simulation:
        lines.append(
            f'  <CoSimulation modelIdentifier="{MODEL}" '
            'canHandleVariableCommunicationStepSize="true"/>'
        )
    units = sorted({v.unit for v in VARIABLES if v.unit})
    lines.append("  <UnitDefinitions>")
    lines += [f'    <Unit name="{unit}"/>' for unit in units]
    lines.append("  </UnitDefinitions>")
    lines.append('  <DefaultExperiment startTime="0" stopTime="60" stepSize="0.01"/>')
    lines.append("  <ModelVariables>")
    for v in VARIABLES:
        unit = f' unit="{v.unit}"' if v.unit else ""
        if version == "2.0":
            extra = ""
            if v.derivative_of:
                extra = f' derivative="{VARIABLES.index(VARIABLES_BY_NAME[v.derivative_of]) + 1}"'
            kind = "Real" if v.type == "Real" else "Boolean"
            inner = f"<{kind}{unit if kind == 'Real' else ''}{_start(v)}{extra}/>"
            lines.append(f"    <ScalarVariable {_attrs(v, version)}>{inner}</ScalarVariable>")
        else:
            kind = "Float64" if v.type == "Real" else "Boolean"
            extra = ""
            if v.derivative_of:
                extra = f' derivative="{VARIABLES.index(VARIABLES_BY_NAME[v.derivative_of])}"'
            lines.append(f"    <{kind} {_attrs(v, version)}{unit}{_start(v)}{extra}/>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    if version == "2.0":
        index = lambda v: VARIABLES.index(v) + 1  # noqa: E731
        lines.append("    <Outputs>")
        lines += [f'      <Unknown index="{index(v)}"/>' for v in outputs]
        lines.append("    </Outputs>")
        lines.append("    <Derivatives>")
        lines += [f'      <Unknown index="{index(v)}"/>' for v in states]
        lines.append("    </Derivatives>")
        lines.append("    <InitialUnknowns>")
        lines += [f'      <Unknown index="{index(v)}"/>' for v in outputs + states]
        lines.append("    </InitialUnknowns>")
    else:
        vr = VARIABLES.index
        lines += [f'    <Output valueReference="{vr(v)}"/>' for v in outputs]
        lines += [f'    <ContinuousStateDerivative valueReference="{vr(v)}"/>' for v in states]
        lines += [f'    <InitialUnknown valueReference="{vr(v)}"/>' for v in outputs + states]
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


VARIABLES_BY_NAME = {v.name: v for v in VARIABLES}


def build(out_dir: Path, version: str = "2.0", co_simulation: bool = False) -> Path:
    """Compile the plant and pack ``OUT_DIR/AUV4DOF.fmu`` (FMI ``version``)."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise RuntimeError("the foreign plant needs a C compiler (gcc)")
    major = version[0]
    platform = "linux64" if major == "2" else "x86_64-linux"
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="foreign-plant-") as work:
        src = Path(work)
        (src / "variables.h").write_text(variables_h())
        (src / "config.h").write_text(config_h(co_simulation))
        (src / "all.c").write_text(
            f'#include "fmi{major}Functions.c"\n#include "model.c"\n#include "cosimulation.c"\n'
        )
        library = src / "binaries" / platform / f"{MODEL}.so"
        library.parent.mkdir(parents=True)
        framework = HERE / "framework"
        subprocess.run(
            [compiler, "-shared", "-fPIC", "-O2", "-Wall", f"-DFMI_VERSION={major}",
             "-DDISABLE_PREFIX", f"-I{src}", f"-I{framework}", f"-I{HERE}",
             str(src / "all.c"), "-o", str(library), "-lm"],
            check=True,
        )  # fmt: skip
        fmu = out_dir / f"{MODEL}.fmu"
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", model_description(version, co_simulation))
            archive.write(library, f"binaries/{platform}/{MODEL}.so")
            archive.write(HERE / "model.c", "sources/model.c")
            archive.writestr("sources/variables.h", variables_h())
    return fmu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--fmi-version", choices=("2", "3"), default="2")
    parser.add_argument("--co-simulation", action="store_true")
    args = parser.parse_args(argv)
    fmu = build(args.out, f"{args.fmi_version}.0", args.co_simulation)
    print(f"built {fmu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
