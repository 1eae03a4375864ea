"""The co-simulation as an SSP 1.0 archive (System Structure and Parameterization) for system-level tools.

``write_ssp(fmus, path)`` writes ``CurvedRailCosim.ssp``, a zip archive with

  SystemStructure.ssd      the system: components ``rail`` and ``vehicle`` (FMI 2.0 co-simulation),
                           their connectors (the coupling variables), the connections
                           vehicle.F_mean[i] -> rail.F[i] (vehicle.F[i] for a vehicle FMU without
                           F_mean), rail.u[i] -> vehicle.u_rail[i], rail.v[i] -> vehicle.v_rail[i],
                           a DefaultExperiment (start, stop) with the fixed communication step as an
                           OSP annotation (com.opensimulationplatform, FixedStepAlgorithm baseStepSize,
                           read by libcosim)
  resources/CurvedRailTrack.fmu, resources/MetroTrain.fmu
  resources/rail.ssv, resources/vehicle.ssv   the parameter values of each component (SSV 1.0),
                           bound to it by a ParameterBinding with ``source``

The parameter values are the case's: those of ``build.rail_parameters_from_case`` and
``build.vehicle_parameters_from_case`` when a case is given, else the FMUs' own start values (which
the builder set from the case). Every parameter of the model description is written, so the
archive is self-describing.

Initialisation (SSP does not fix it; tools differ) and which coupling of the archive runs stably
under which tool: docs/cosimulation.md (other masters) and docs/modelica.md (SSP archives).
"""
from __future__ import annotations

import math
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from fmpy import read_model_description

from . import build

from .. import cases

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
ARCHIVE = "CurvedRailCosim.ssp"
ARCHIVE_CONTACT = "CurvedRailCosimContact.ssp"     # the contact-in-track form (railcosim.jobs.contact_form)
_TYPES = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"}


def _fmt(kind: str, value) -> str:
    if kind == "Real":
        return repr(float(value))
    if kind == "Integer":
        return str(int(value))
    if kind == "Boolean":
        return "true" if value in (True, 1, "1", "true") else "false"
    return str(value)


def _start(v):
    s = v.start
    if s is None:
        return None
    if v.type == "Real":
        return float(s)
    if v.type in ("Integer", "Enumeration"):
        return int(s)
    if v.type == "Boolean":
        return s in (True, "true", "1", 1)
    return str(s)


def coupling(vehicle_md, n_wheels: int, rail_md=None) -> list[tuple[str, str, str, str]]:
    """(start element, start connector, end element, end connector) of the rail-vehicle coupling.
    The contact-in-track form (a rail with inputs z_wheel[i]) is wired for a Jacobi master:
    vehicle.z_wheel, v_wheel -> rail.z_wheel, v_wheel; rail.F_end -> vehicle.F (railcosim.jobs.contact_form)."""
    if rail_md is not None and any(v.name == "z_wheel[1]" and v.causality == "input" for v in rail_md.modelVariables):
        return [(c.src, c.src_var, c.dst, c.dst_var) for c in build.contact_connections(n_wheels, "jacobi")]
    names = {v.name for v in vehicle_md.modelVariables}
    force = "F_mean" if "F_mean[1]" in names else "F"
    out = []
    for i in range(1, n_wheels + 1):
        out += [("vehicle", f"{force}[{i}]", "rail", f"F[{i}]"),
                ("rail", f"u[{i}]", "vehicle", f"u_rail[{i}]"),
                ("rail", f"v[{i}]", "vehicle", f"v_rail[{i}]")]
    rail_names = {v.name for v in rail_md.modelVariables} if rail_md is not None else set()
    if "Fy[1]" in names and "Fy[1]" in rail_names:       # both planes: the lateral forces on the rail head
        out += [("vehicle", f"Fy[{i}]", "rail", f"Fy[{i}]") for i in range(1, n_wheels + 1)]
    return out


def parameter_set(md, name: str, values: dict | None = None) -> ET.Element:
    """An ssv:ParameterSet with every parameter of the model description (``values`` override)."""
    values = values or {}
    ps = ET.Element(f"{{{SSV}}}ParameterSet", {"version": "1.0", "name": name})
    params = ET.SubElement(ps, f"{{{SSV}}}Parameters")
    for v in md.modelVariables:
        if v.causality != "parameter" or v.type not in _TYPES:
            continue
        value = values.get(v.name, _start(v))
        if value is None:
            continue
        kind = _TYPES[v.type]
        p = ET.SubElement(params, f"{{{SSV}}}Parameter", {"name": v.name})
        ET.SubElement(p, f"{{{SSV}}}{kind}", {"value": _fmt(kind, value)})   # SI units of the FMU
    return ps


def _register_namespaces():
    for prefix, uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("osp", OSP)):
        ET.register_namespace(prefix, uri)   # libcosim reads the prefixes literally: keep these


def system_structure(fmus: dict, step: float, stop_time: float, start_time: float = 0.0,
                     name: str = "CurvedRailCosim", components: dict | None = None, con=None) -> ET.Element:
    """The SystemStructure.ssd tree of the rail and vehicle FMUs (paths). ``components``:
    component name -> key of ``fmus`` (default: rail, vehicle); ``con``: the connections
    (start element, start connector, end element, end connector), default :func:`coupling`."""
    _register_namespaces()
    mds = {k: read_model_description(str(p)) for k, p in fmus.items()}
    components = components or {"rail": "rail", "vehicle": "vehicle"}
    if con is None:
        n = sum(1 for v in mds["rail"].modelVariables if v.name.startswith(("F[", "z_wheel[")) and v.causality == "input")
        con = coupling(mds["vehicle"], n, mds["rail"])
    root = ET.Element(f"{{{SSD}}}SystemStructureDescription", {"version": "1.0", "name": name})
    system = ET.SubElement(root, f"{{{SSD}}}System", {
        "name": "PassBy", "description": "Flexible curved rail (CurvedRailTrack) under a metro train (MetroTrain), "
                                         "coupled through the wheel/rail contact forces and rail displacements"
                                         + ("; both rails of the curve" if len(components) > 2 else "")})
    elements = ET.SubElement(system, f"{{{SSD}}}Elements")
    used = {}
    for s, sv, d, dv in con:
        used.setdefault(s, {})[sv] = "output"
        used.setdefault(d, {})[dv] = "input"
    for comp, key in components.items():
        md = mds[key]
        fname = Path(fmus[key]).name
        e = ET.SubElement(elements, f"{{{SSD}}}Component", {
            "name": comp, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{fname}",
            "description": md.description or ""})
        conns = ET.SubElement(e, f"{{{SSD}}}Connectors")
        for var, kind in used[comp].items():
            c = ET.SubElement(conns, f"{{{SSD}}}Connector", {"name": var, "kind": kind})
            ET.SubElement(c, f"{{{SSC}}}Real")      # units as in the model description (SI)
        pb = ET.SubElement(e, f"{{{SSD}}}ParameterBindings")
        ET.SubElement(pb, f"{{{SSD}}}ParameterBinding", {"source": f"resources/{comp}.ssv"})
    conn = ET.SubElement(system, f"{{{SSD}}}Connections")
    for s, sv, d, dv in con:
        ET.SubElement(conn, f"{{{SSD}}}Connection", {"startElement": s, "startConnector": sv,
                                                      "endElement": d, "endConnector": dv})
    de = ET.SubElement(root, f"{{{SSD}}}DefaultExperiment", {"startTime": repr(float(start_time)),
                                                              "stopTime": repr(float(stop_time))})
    ann = ET.SubElement(ET.SubElement(de, f"{{{SSD}}}Annotations"), f"{{{SSC}}}Annotation",
                        {"type": "com.opensimulationplatform"})
    alg = ET.SubElement(ann, f"{{{OSP}}}Algorithm")
    ET.SubElement(alg, f"{{{OSP}}}FixedStepAlgorithm", {"baseStepSize": repr(float(step))})
    return root


def case_parameters(case: dict) -> dict:
    """Parameter values of the case per component: {'rail': {...}, 'vehicle': {...}}."""
    from curvedrail.vehicle import VehicleModel


    model = VehicleModel(cases.train_from(case))
    s0 = model.wheel_positions(cases.front_position(case))
    rail = dict(build.rail_parameters_from_case(case, s0))
    rail.update({f"wheel.s0[{i + 1}]": float(s) for i, s in enumerate(s0)})
    veh, _ = build.vehicle_parameters_from_case(case)
    if veh.get("roughness.type") == cases.ROUGHNESS_TYPES["file"] and veh.get("roughness.file"):
        veh["roughness.file"] = Path(veh["roughness.file"]).name     # shipped inside the vehicle FMU
    # the contact form's rail also takes the static loads and the contact and roughness values
    rail.update({f"wheel.F_static[{i + 1}]": float(F) for i, F in enumerate(model.static_wheel_loads())})
    rail.update({k: v for k, v in veh.items() if k in ("wheel.radius", "contact.tread") or k.startswith("roughness.")})
    return {"rail": rail, "vehicle": veh}


def write_ssp(fmus: dict, path: Path, case: dict | None = None, step: float | None = None,
              stop_time: float | None = None) -> Path:
    """Write the SSP archive ``path`` (a .ssp file) holding the rail and vehicle FMUs ``fmus``
    ({'rail': path, 'vehicle': path}); parameters, step and stop time from ``case`` if given.
    Returns the path, or None (nothing written) unless both FMUs are given."""
    if "rail" not in fmus or "vehicle" not in fmus:
        return None
    path = Path(path)
    values = case_parameters(case) if case is not None else {"rail": {}, "vehicle": {}}
    sim = (case or {}).get("simulation", {})
    if step is None:
        step = float(sim.get("dt_s", 1e-4))
        if case is not None and "z_wheel[1]" in {v.name for v in read_model_description(str(fmus["rail"])).modelVariables}:
            step = build.contact_steps(case)[1]
    if stop_time is None:
        stop_time = float(sim.get("duration_s") or 0.0)
        if not stop_time > 0 and case is not None:
            stop_time = cases.default_duration(case)
        if not (stop_time > 0 and math.isfinite(stop_time)):
            stop_time = 1.0
    _register_namespaces()
    root = system_structure(fmus, step, stop_time)
    with tempfile.TemporaryDirectory() as tmp:
        tmp_ssp = Path(tmp) / path.name
        with zipfile.ZipFile(tmp_ssp, "w", zipfile.ZIP_DEFLATED) as z:
            ET.indent(root)
            z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
            for comp in ("rail", "vehicle"):
                md = read_model_description(str(fmus[comp]))
                ps = parameter_set(md, comp, values.get(comp))
                ET.indent(ps)
                z.writestr(f"resources/{comp}.ssv", ET.tostring(ps, encoding="UTF-8", xml_declaration=True))
                # stored as they are: an FMU is a zip archive already (compressing it again costs
                # seconds for 1 % of its size)
                z.write(fmus[comp], f"resources/{Path(fmus[comp]).name}", compress_type=zipfile.ZIP_STORED)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp_ssp.replace(path)
    return path
