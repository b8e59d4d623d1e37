"""Interface contracts of FMU roles, read from a contract file, and a checker for any FMU.

The contract file (``contracts.json``, written by ``build.py`` beside the FMUs it builds)
holds every built FMU's variables and the roles: for each, the FMU built for it and the
variables any FMU in the role must have (``required``, with causality and type) or may
lack (``optional`` inputs: left unconnected). Extra variables are welcome.
``python -m cosim check FMU --role ROLE`` applies one.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.base import files
from cosim.base.errors import InputError
from cosim.config import paths
from cosim.config.names import renamed
from cosim.fmi import versions as fmi
from cosim.fmi.fmu_files import model_description

FORMAT = "cosim-contracts/1"
FILE = "contracts.json"


@dataclass(frozen=True)
class RoleContract:
    """One role: name -> (causality, type) of the variables it requires and allows."""

    name: str
    model: str
    required: dict[str, tuple[str, str]]
    optional: dict[str, tuple[str, str]]


@dataclass(frozen=True)
class Contracts:
    """A contract file: every FMU's variables (as written) and the roles."""

    path: Path
    fmus: dict[str, dict[str, Any]]
    roles: dict[str, RoleContract]

    def role(self, name: str) -> RoleContract:
        """The contract of role ``name`` (an :class:`InputError` names the known ones)."""
        if name not in self.roles:
            raise InputError(
                f"unknown role {name!r} (roles in {self.path}: {', '.join(self.roles) or 'none'})"
            )
        return self.roles[name]


def load(path: Path | None = None) -> Contracts:
    """Read a contract file (default: ``contracts.json`` in the FMU folder)."""
    path = Path(path) if path is not None else paths.fmu_dir() / FILE
    if not path.exists():
        raise InputError(
            f"contract file {path} not found: build the FMUs (python -m cosim build) or give "
            "--contract FILE"
        )
    try:
        data = json.loads(files.read_text(path, "text", "contract file"))
    except (ValueError, RecursionError) as exc:
        raise InputError(f"contract file {path} cannot be read: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(f"contract file {path} is not a {FORMAT} file")
    try:
        return Contracts(path, _fmus(data["fmus"]), _roles(data["roles"]))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"contract file {path} is malformed: {type(exc).__name__} {exc}") from None


def _fmus(value: Any) -> dict[str, dict[str, Any]]:
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise ValueError("fmus must map model names to tables")
    return value


def _pairs(value: Any, where: str) -> dict[str, tuple[str, str]]:
    if not isinstance(value, dict):
        raise ValueError(f"{where} must map variable names to [causality, type]")
    out = {}
    for name, pair in value.items():
        if not (
            isinstance(pair, list) and len(pair) == 2 and all(isinstance(p, str) for p in pair)
        ):
            raise ValueError(f"{where}.{name} must be [causality, type]")
        out[str(name)] = (pair[0], pair[1])
    return out


def _roles(value: Any) -> dict[str, RoleContract]:
    if not isinstance(value, dict):
        raise ValueError("roles must be a table")
    roles = {}
    for name, spec in value.items():
        if not isinstance(spec, dict) or not isinstance(spec.get("model"), str):
            raise ValueError(f"role {name} needs a model name")
        roles[name] = RoleContract(
            name,
            spec["model"],
            _pairs(spec.get("required"), f"{name}.required"),
            _pairs(spec.get("optional", {}), f"{name}.optional"),
        )
    return roles


def problems(
    fmu: Path, role: RoleContract, names: Mapping[str, str] | None = None
) -> tuple[list[str], list[str]]:
    """Every way ``fmu`` (seen through the names map ``names``) departs from ``role``
    (empty: it honours it), and the optional variables it lacks (allowed; reported)."""
    md = renamed(model_description(Path(fmu), InputError), names or {}, f"FMU {fmu}")
    found = []
    have = {v.name: v for v in md.modelVariables}
    for name, (causality, kind) in role.required.items():
        var = have.get(name)
        if var is None:
            found.append(f"missing {causality} {name} ({kind})")
        elif var.causality != causality:
            found.append(f"{name} is {var.causality}, expected {causality}")
        elif fmi.kind(var) != kind:
            found.append(f"{name} is {var.type}, expected {kind}")
    optional = []
    for name, (causality, kind) in role.optional.items():
        var = have.get(name)
        if var is None:
            optional.append(f"no {causality} {name} ({kind}): left unconnected")
        elif var.causality != causality or fmi.kind(var) != kind:
            found.append(f"{name} is {var.causality} {var.type}, expected {causality} {kind}")
    return found, optional
