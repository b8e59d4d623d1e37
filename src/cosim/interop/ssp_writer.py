"""SSP 1.0 system structures of a scenario (read back by :mod:`cosim.config.ssp`).

:func:`cosim.interop.export.export_ssp` writes a self-contained archive: ``SystemStructure.ssd``
(components, connectors, connections, default experiment with the OSP fixed-step annotation that
libcosim reads for the step size), the FMUs under ``resources/`` and the applied parameter
values (every layer: scenario, controller, ``--parameters``, ``--set``) as one SSP parameter
set per component, ``resources/parameters/<component>.ssv``, bound by that component's
``ParameterBinding source``. Per component, because libcosim and ecos read component
bindings only (a system-level binding is ignored by both); each set is named ``scenario``,
the name ecos applies sets by. :func:`cosim.interop.export.export_osp` writes a folder with the FMUs
and an ``OspSystemStructure.xml``. ``load_ssp`` turns an archive back into a :class:`Scenario`
for our master, reading parameter bindings inline or from ``.ssv`` files in the archive, on
components and on the system (names ``component.parameter``); entries that would land
outside the extraction folder are refused first.

The XML is written with ElementTree: pyssp-standard 0.9.1 reads and writes SSDs, but cannot
read annotations (a TODO in its code), and the step size lives in one.
"""

from __future__ import annotations

from xml.etree import ElementTree as ET

from cosim.config.events import Event
from cosim.config.integration import MODEL_EXCHANGE, Solver
from cosim.config.names import theirs
from cosim.config.parameters import ParameterValue
from cosim.config.scenario import Component, Scenario
from cosim.config.ssp import NS
from cosim.fmi.versions import kind
from cosim.run.checks import model_variables, typed_parameters

#: Name of every component's inline parameter set (ecos applies a set chosen by name).
PARAMETER_SET = "scenario"
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _sub(parent, prefix, tag, **attrib):
    return ET.SubElement(parent, _q(prefix, tag), {k: str(v) for k, v in attrib.items()})


def system_structure(
    sc: Scenario,
    applied: dict[str, dict[str, ParameterValue]] | None = None,
    files: tuple[tuple[str, str], ...] = (),
) -> ET.Element:
    """The ``SystemStructure.ssd`` tree of a prepared scenario (FMUs under resources/);
    a component with ``applied`` values binds its parameter file. ``files`` are the
    (component, parameter) whose value is a file the archive carries (under
    ``resources/files/``, named relative to the archive's root)."""
    applied = applied_parameters(sc) if applied is None else applied
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": sc.name})
    system = _sub(root, "ssd", "System", name=sc.name, description=sc.description)
    elements = _sub(system, "ssd", "Elements")
    for comp in sc.components:
        _component(elements, comp, bool(applied.get(comp.name)))
    connections = _sub(system, "ssd", "Connections")
    by_name = {comp.name: comp for comp in sc.components}
    for c in sc.connections:
        _sub(
            connections,
            "ssd",
            "Connection",
            startElement=c.source,
            startConnector=theirs(by_name[c.source].names, c.source_var),
            endElement=c.target,
            endConnector=theirs(by_name[c.target].names, c.target_var),
        )
    experiment = _sub(
        root, "ssd", "DefaultExperiment", startTime=repr(sc.start_time), stopTime=repr(sc.stop_time)
    )
    annotations = _sub(experiment, "ssd", "Annotations")
    osp = _sub(annotations, "ssc", "Annotation", type="com.opensimulationplatform")
    _sub(
        _sub(osp, "osp", "Algorithm"), "osp", "FixedStepAlgorithm", baseStepSize=repr(sc.step_size)
    )
    _annotation(_sub(annotations, "ssc", "Annotation", type="com.auv-cosim"), sc, files)
    ET.indent(root)
    return root


#: The variable types SSP 1.0 connectors carry (FMI 2.0's: FMI 3.0's Float64 is Real).
_CONNECTED = ("Real", "Boolean", "String")


def _component(elements: ET.Element, comp: Component, bound: bool) -> None:
    """A component's element: its FMU, its connectors under the FMU's own names (SSP
    tools read them) and, if ``bound``, the binding of its parameter file."""
    element = _sub(
        elements,
        "ssd",
        "Component",
        name=comp.name,
        type="application/x-fmu-sharedlibrary",
        source=f"resources/{comp.fmu.name}",
        **({"implementation": "ModelExchange"} if comp.interface == MODEL_EXCHANGE else {}),
    )
    connectors = _sub(element, "ssd", "Connectors")
    for v in model_variables(comp).values():
        if v.causality in ("input", "output", "parameter") and kind(v) in _CONNECTED:
            name = theirs(comp.names, v.name)
            connector = _sub(connectors, "ssd", "Connector", name=name, kind=v.causality)
            _sub(connector, "ssc", kind(v))
    if bound:
        bindings = _sub(element, "ssd", "ParameterBindings")
        _sub(bindings, "ssd", "ParameterBinding", source=parameter_file(comp.name))


def _annotation(ours: ET.Element, sc: Scenario, files: tuple[tuple[str, str], ...]) -> None:
    """Our annotation (one ``cosim:Master``, as an ``ssc:Annotation`` holds one element in
    SSP 1.0): what our loader reads back and other tools ignore (export warns of events)."""
    master = _sub(ours, "cosim", "Master", algorithm=sc.algorithm, controller=sc.controller or "")
    for item in sc.record:
        _sub(master, "cosim", "Record", variable=item)
    for comp in sc.components:
        if comp.role:
            _sub(master, "cosim", "Role", component=comp.name, role=comp.role)
    for key, value in sc.metric_options.items():
        _sub(master, "cosim", "MetricOption", name=key, value=repr(value))
    for component, parameter in files:  # relative to the archive: our loader resolves it
        _sub(master, "cosim", "File", component=component, parameter=parameter)
    for comp in sc.components:  # the scenario's names of the FMU's variables, and solvers
        for name, fmu_name in comp.names.items():
            _sub(master, "cosim", "Name", component=comp.name, name=name, variable=fmu_name)
        if comp.interface == MODEL_EXCHANGE or comp.solver != Solver():
            _solver(master, comp)
    for e in sc.events:  # cosim.config.events
        _sub(master, "cosim", "Event", **_event_attributes(e))


def _solver(master: ET.Element, comp: Component) -> None:
    """A Model Exchange component's solver and its settings."""
    settings = {
        k: repr(v) for k, v in comp.solver.describe().items() if k != "method" and v is not None
    }
    _sub(master, "cosim", "Solver", component=comp.name, method=comp.solver.method, **settings)


def _event_attributes(e: Event) -> dict[str, str]:
    """An event as the attributes of its ``cosim:Event``."""
    attrib = {"name": e.name, "at": repr(e.at), "target": e.target, "action": e.action}
    if e.until is not None:
        attrib["until"] = repr(e.until)
    if e.action != "hold":
        attrib["value"] = repr(e.value)
    if e.seed is not None:
        attrib["seed"] = str(e.seed)
    return attrib


def parameter_file(component: str) -> str:
    """Where the archive keeps a component's parameter set (relative to its root)."""
    return f"resources/parameters/{component}.ssv"


def applied_parameters(sc: Scenario) -> dict[str, dict[str, ParameterValue]]:
    """Each component's parameter values under the FMU's own names, typed as its FMU
    declares them (checked: an unknown name or a wrong type is an :class:`InputError`)."""
    return {
        comp.name: {
            theirs(comp.names, var.name): value
            for var, value in typed_parameters(comp, model_variables(comp), [])
        }
        for comp in sc.components
    }
