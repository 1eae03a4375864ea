"""Building the FMUs with pythonfmu, and mending what pythonfmu leaves out of the model description.

Contract of an entry script (fmu_src/<Model>.py, class <Model>): it reads ``<Model>.json`` from its
resources folder (number of wheels, default parameter values, start values of inputs) and needs
the modules of the ``curvedrail`` package it imports, which are bundled into the resources
(:func:`shipped_modules`). pythonfmu writes no units and no
output dependencies: :func:`postprocess_model_description` adds UnitDefinitions, the unit of every
Real and ``dependencies=""`` for outputs that do not depend directly on any input (a master that
sees false feedthrough reports an algebraic loop).
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

import curvedrail
from curvedrail.params import RAIL_DISTANCE_M

from .. import cases

# SI base-unit exponents of the unit names used by the FMUs (kg, m, s, rad).
UNITS = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "m/N": {"kg": -1, "s": 2}, "N.s/m": {"kg": 1, "s": -1}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "kg/m3": {"kg": 1, "m": -3}, "m2": {"m": 2}, "m4": {"m": 4}, "m6": {"m": 6}, "1/m": {"m": -1},
    "Hz": {"s": -1}, "s": {"s": 1}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2}, "rad": {"rad": 1},
    "rad/s2": {"rad": 1, "s": -2}, "1": {},
}


def entry_script(model: str) -> Path:
    """Path of the pythonfmu entry script ``<model>.py`` (installed as a top-level module)."""
    spec = importlib.util.find_spec(model)
    if spec is None or spec.origin is None:
        raise FileNotFoundError(f"entry script {model}.py not found (is the project installed?)")
    return Path(spec.origin)


def build_fmu(model: str, config: dict, out_dir: Path, units: dict[str, str], no_feedthrough: bool = True,
              extra_resources: dict[str, Path] | None = None, default_experiment: dict | None = None) -> Path:
    """Build ``out_dir/<model>.fmu`` from fmu_src/<model>.py with ``config`` as <model>.json.

    ``units``: FMI variable name -> unit name (a key of UNITS); ``extra_resources``: name inside
    the resources folder -> file or folder to copy there (e.g. shipped Green's function caches).
    """
    from pythonfmu.builder import FmuBuilder

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    script = entry_script(model)
    with tempfile.TemporaryDirectory(prefix=f"{model}_") as tmp:
        tmp = Path(tmp)
        cfg = tmp / f"{model}.json"
        cfg.write_text(json.dumps(config, indent=1))
        req = tmp / "requirements.txt"
        req.write_text(fmu_requirements())
        package = tmp / "curvedrail"
        root = Path(curvedrail.__file__).parent
        for rel in shipped_modules((script, entry_script("curvedrail_fmi"))):
            (package / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(root / rel, package / rel)
        files = [package, entry_script("curvedrail_fmi"), cfg, req]
        for name, src in (extra_resources or {}).items():
            dst = tmp / name
            if Path(src).is_dir():
                shutil.copytree(src, dst, ignore=shutil.ignore_patterns("*.tmp.npz"))
            else:
                shutil.copy2(src, dst)
            files.append(dst)
        fmu = FmuBuilder.build_FMU(script, dest=out_dir, project_files=files,
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True,
                                   needsExecutionTool=True)
    _strip_pycache(fmu)
    _ensure_binaries(Path(fmu))
    postprocess_model_description(fmu, units, no_feedthrough, default_experiment)
    return Path(fmu)


def _module_file(root: Path, dotted: str) -> Path | None:
    """The file of module ``curvedrail.<dotted>`` below the package folder ``root`` (None: not a module)."""
    base = root.joinpath(*dotted.split(".")) if dotted else root
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def shipped_modules(scripts) -> list[Path]:
    """The curvedrail modules an FMU ships (paths relative to the package folder): those its entry
    scripts import, at any depth and also inside functions (found in the source with ast), the
    ``__init__`` of every package on their way, and the compiled kernels loaded by name
    (``kernels.load("rail")`` -> kernels/rail.py)."""
    import ast

    root = Path(curvedrail.__file__).parent
    todo, seen = [], set()

    def add(dotted: str):
        parts = dotted.split(".") if dotted else []
        for k in range(len(parts) + 1):             # the packages on the way, then the module
            f = _module_file(root, ".".join(parts[:k]))
            if f is not None and f not in seen:
                seen.add(f)
                todo.append(f)

    def names_of(package: str, node) -> None:
        add(package)
        for a in node.names:                        # from X import a: a may be a submodule
            sub = f"{package}.{a.name}" if package else a.name
            if _module_file(root, sub) is not None:
                add(sub)

    def scan(path: Path, here: str | None):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name == "curvedrail" or a.name.startswith("curvedrail."):
                        add(a.name[len("curvedrail."):] if "." in a.name else "")
            elif isinstance(node, ast.ImportFrom):
                if node.level == 0 and node.module and (node.module + ".").startswith("curvedrail."):
                    names_of(node.module[len("curvedrail."):].lstrip("."), node)
                elif node.level and here is not None:
                    base = here.split(".") if here else []
                    base = base[:len(base) - (node.level - 1)]
                    names_of(".".join(base + (node.module.split(".") if node.module else [])), node)
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                  and node.func.attr == "load" and isinstance(node.func.value, ast.Name)
                  and node.func.value.id == "kernels" and node.args
                  and isinstance(node.args[0], ast.Constant)):
                add(f"kernels.{node.args[0].value}")

    for s in scripts:
        scan(Path(s), None)
    while todo:
        f = todo.pop()
        rel = f.relative_to(root)
        package = ".".join(rel.parent.parts)        # the package a relative import starts from
        scan(f, package)
    return sorted(f.relative_to(root) for f in seen)


#: The Python packages the FMUs' code imports (curvedrail and pythonfmu travel inside the FMU).
FMU_PACKAGES = ("numpy", "scipy", "numba")
#: Their ranges if the project's metadata cannot be read (the same as pyproject.toml's).
_FALLBACK_RANGES = {"numpy": ">=1.26,<3", "scipy": ">=1.11,<2", "numba": ">=0.59,<1"}


def fmu_requirements() -> str:
    """resources/requirements.txt of every FMU: the packages of :data:`FMU_PACKAGES` with the
    project's own version ranges (pyproject.toml, read from the installed metadata), for
    ``pythonfmu deploy -f X.fmu`` (which runs ``pip install -r`` on it) or ``pip install -r``."""
    from importlib import metadata

    ranges = dict(_FALLBACK_RANGES)
    try:
        for req in metadata.requires("curvedrail") or ():
            spec = req.split(";")[0].strip()              # e.g. 'numpy<3,>=1.26'
            for pkg in FMU_PACKAGES:
                if spec.startswith(pkg) and not spec[len(pkg):len(pkg) + 1].isalnum():
                    ranges[pkg] = ",".join(sorted(spec[len(pkg):].replace(" ", "").split(","), reverse=True))
    except metadata.PackageNotFoundError:
        pass
    lines = ["# Python packages this FMU's Python code needs (CPython >= 3.11, 64-bit Linux or Windows).",
             "# Install them into the Python environment of the host process:",
             "#   pythonfmu deploy -f THIS.fmu      (or: pip install -r resources/requirements.txt)",
             "# numba is optional: without it the FMU runs its numpy code (slower, same results).",
             "# curvedrail and pythonfmu's Python part travel inside the FMU (resources/)."]
    return "\n".join(lines + [f"{pkg}{ranges[pkg]}" for pkg in FMU_PACKAGES]) + "\n"


def _ensure_binaries(fmu: Path):
    """Add pythonfmu's binaries if the archive has none. In a process that has instantiated a
    pythonfmu FMU, ``import pythonfmu`` can resolve to the copy embedded in that FMU's resources,
    which has no binaries, and FmuBuilder then silently builds an FMU without them."""
    from importlib import metadata

    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        model = ET.fromstring(z.read("modelDescription.xml")).find("CoSimulation").get("modelIdentifier")
    if any(n.startswith("binaries/") and not n.endswith("/") for n in names):
        return
    src = Path(metadata.distribution("pythonfmu").locate_file("pythonfmu")) / "resources" / "binaries"
    libs = [p for ext in ("*.so", "*.dll", "*.dylib") for p in src.rglob(ext)]
    if not libs:
        raise FileNotFoundError(f"pythonfmu's binaries not found in {src}: cannot build {fmu.name}")
    with zipfile.ZipFile(fmu, "a") as z:
        for lib in libs:
            rel = lib.relative_to(src)
            z.write(lib, arcname=f"binaries/{rel.parent.as_posix()}/{model}{lib.suffix}")


def _strip_pycache(fmu: Path):
    """Rewrite the archive without __pycache__ entries (they are interpreter-specific)."""
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if "__pycache__" not in item.filename:
                zout.writestr(item, zin.read(item.filename))
    tmp.replace(fmu)


#: Outputs with direct feedthrough (name prefix -> the prefix of the inputs they depend on): the
#: rail's model after the coming step depends on the forces F_sub set for it.
FEEDTHROUGH = {"u_next[": "F_sub[", "u_free_sub_next[": "F_sub["}


def postprocess_model_description(fmu: Path, units: dict[str, str], no_feedthrough: bool = True,
                                  default_experiment: dict | None = None):
    """Add UnitDefinitions and units, output dependencies (none, except :data:`FEEDTHROUGH`) and a
    default experiment in place."""
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as z:
        xml = z.read("modelDescription.xml")
        others = {i.filename: z.read(i.filename) for i in z.infolist() if i.filename != "modelDescription.xml"}
    root = ET.fromstring(xml)
    used = sorted({units[v.get("name")] for v in root.iter("ScalarVariable")
                   if v.get("name") in units and units[v.get("name")] not in ("", "1")})
    if used:
        ud = ET.Element("UnitDefinitions")
        for name in used:
            u = ET.SubElement(ud, "Unit", name=name)
            ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
        # UnitDefinitions comes after LogCategories? FMI 2.0 order: UnitDefinitions, TypeDefinitions,
        # LogCategories, DefaultExperiment, VendorAnnotations, ModelVariables, ModelStructure.
        idx = [i for i, c in enumerate(root) if c.tag in ("CoSimulation", "ModelExchange")]
        root.insert(idx[-1] + 1 if idx else 0, ud)
    for v in root.iter("ScalarVariable"):
        unit = units.get(v.get("name"))
        real = v.find("Real")
        if unit and unit != "1" and real is not None:
            real.set("unit", unit)
    if default_experiment:
        old = root.find("DefaultExperiment")
        if old is not None:
            root.remove(old)
        de = ET.Element("DefaultExperiment", {k: repr(float(x)) for k, x in default_experiment.items()})
        mv = list(root).index(root.find("ModelVariables"))
        root.insert(mv, de)
    if no_feedthrough:
        outputs = root.find("ModelStructure/Outputs")
        if outputs is not None:
            svs = list(root.find("ModelVariables"))
            inputs = {src: [str(k + 1) for k, v in enumerate(svs) if v.get("name").startswith(src)
                            and v.get("causality") == "input"] for src in set(FEEDTHROUGH.values())}
            for unk in outputs:
                name = svs[int(unk.get("index")) - 1].get("name")
                src = next((s for p, s in FEEDTHROUGH.items() if name.startswith(p)), None)
                deps = inputs[src] if src else []
                unk.set("dependencies", " ".join(deps))
                if deps:
                    unk.set("dependenciesKind", " ".join(["fixed"] * len(deps)))
    _initial_unknowns(root)
    ET.indent(root)
    data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", data)
        for name, content in others.items():
            z.writestr(name, content)
    tmp.replace(fmu)


def _initial_unknowns(root):
    """ModelStructure/InitialUnknowns as FMI 2.0 requires it (pythonfmu writes none): the
    calculated parameters and the outputs whose initial value is calculated or approximate, each
    without a dependencies attribute (it may depend on every known)."""
    svs = list(root.find("ModelVariables"))
    idx = [k + 1 for k, v in enumerate(svs) if v.get("causality") == "calculatedParameter"
           or (v.get("causality") == "output" and v.get("initial") in ("approx", "calculated"))]
    ms = root.find("ModelStructure")
    old = ms.find("InitialUnknowns")
    if old is not None:
        ms.remove(old)
    if idx:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for k in idx:
            ET.SubElement(iu, "Unknown", index=str(k))


# ----------------------------------------------------------------------------------------------
# The rail FMU
# ----------------------------------------------------------------------------------------------
def substep_units(per_substep: dict[str, str], per_pair: dict[str, str], n_wheels: int, K: int) -> dict[str, str]:
    """Units of the substep variables: name[i,k] for ``per_substep`` (name -> unit), name[i,k,j]
    (j <= k) for ``per_pair``."""
    out = {}
    for i in range(1, n_wheels + 1):
        for k in range(1, K + 1):
            out.update({f"{name}[{i},{k}]": unit for name, unit in per_substep.items()})
            out.update({f"{name}[{i},{k},{j}]": unit for name, unit in per_pair.items() for j in range(1, k + 1)})
    return out


def rail_units(n_wheels: int, substeps: int = 0, lateral: bool = False) -> dict[str, str]:
    from curvedrail.models.track_model import LATERAL_PARAMETERS, RAIL_PARAMETERS

    units = {p.name: p.unit for p in RAIL_PARAMETERS + (LATERAL_PARAMETERS if lateral else ()) if not p.integer}
    if lateral:
        units.update({f"{x}[{i}]": u for i in range(1, n_wheels + 1)
                      for x, u in (("Fy", "N"), ("uy", "m"), ("uy_free", "m"), ("C_yy", "m/N"), ("C_zy", "m/N"),
                                   ("C_yz", "m/N"))})
        units.update(substep_units({"C_zy_sub": "m/N", "C_yz_sub": "m/N"}, {}, n_wheels, substeps))
        units.update({"obs.uy": "m", "obs.vy": "m/s", "obs.ay": "m/s2"})
        for k in range(1, substeps + 1):
            units.update({f"obs.uy_sub[{k}]": "m", f"obs.vy_sub[{k}]": "m/s", f"obs.ay_sub[{k}]": "m/s2"})
    for i in range(1, n_wheels + 1):
        units.update({f"F[{i}]": "N", f"u[{i}]": "m", f"v[{i}]": "m/s", f"wheel.s0[{i}]": "m", f"wheel.e[{i}]": "m",
                      f"phi[{i}]": "rad",
                      f"u_free[{i}]": "m", f"C[{i}]": "m/N"})
    units.update({"obs.u": "m", "obs.v": "m/s", "obs.a": "m/s2"})
    units.update(substep_units({"F_sub": "N", "u_sub": "m", "u_free_sub": "m", "u_free_sub_next": "m"},
                               {"C_sub": "m/N", "C_sub_next": "m/N"}, n_wheels, substeps))
    if substeps:
        units.update({f"u_next[{i}]": "m" for i in range(1, n_wheels + 1)})
    for k in range(1, substeps + 1):
        units.update({f"obs.u_sub[{k}]": "m", f"obs.v_sub[{k}]": "m/s", f"obs.a_sub[{k}]": "m/s2"})
    return units


def own_table_rows(spacing: float, speed: float, dt: float) -> int:
    """Rows of the own-kernel table (own.C, rail_own.C): the rail's internal steps per bay."""
    from curvedrail.greens import lattice

    return lattice(float(spacing), float(speed), float(dt))[0]


def own_table_units(prefix: str, n_wheels: int, M: int, K: int) -> dict[str, str]:
    """Units of the own-kernel table variables <prefix>.dt, <prefix>.C[p,l]."""
    units = {f"{prefix}.dt": "s"} if M and K else {}
    units.update({f"{prefix}.C[{p},{lag}]": "m/N" for p in range(1, M + 1) for lag in range(1, K + 1)})
    return units


def build_rail_fmu(parameters: dict, n_wheels: int, out_dir: Path, static_forces=None,
                   ship_greens: bool = True, stop_time: float = 1.0, roll_outputs: bool | None = None,
                   substeps: int = 0, lateral: bool = False, static_lateral_forces=None) -> Path:
    """CurvedRailTrack.fmu for ``n_wheels`` wheels with the given default parameters; with
    ``substeps`` K > 0 also the substep interface for communication steps of K internal steps
    (inputs F_sub[i,k], outputs u_sub, u_free_sub, C_sub, obs.*_sub; parameter coupling.substeps).
    With ``lateral`` the rail in both planes: inputs Fy[i] (start values ``static_lateral_forces``),
    outputs uy[i] and phi[i], the parameters of track_model.LATERAL_PARAMETERS (in ``parameters``,
    e.g. from :func:`rail_parameters_from_case` of a case with ``[fmu] lateral = true``).

    With ``ship_greens`` the Green's function tables of these parameters are computed (or taken
    from the user cache) and shipped in resources/greens, so that initialising the FMU with its
    default parameters loads them instead of computing them.
    """
    static = [float(x) for x in (static_forces if static_forces is not None else np.zeros(n_wheels))]
    if roll_outputs is None:   # the twist outputs come with eccentric contact
        roll_outputs = any(parameters.get(f"wheel.e[{i}]", 0.0) != 0.0 for i in range(1, n_wheels + 1))
    M = own_table_rows(parameters["track.spacing"], parameters["speed"], parameters["solver.dt"]) if substeps else 0
    if lateral:
        from curvedrail.models.track_model import lateral_defaults

        parameters = {**lateral_defaults(int(parameters.get("support.type", 0)) == 1), **parameters}
    config = {"n_wheels": int(n_wheels), "parameters": parameters, "static_forces": static,
              "roll_outputs": bool(roll_outputs), "substeps": int(substeps), "own_table_rows": M}
    if lateral:
        config["lateral"] = True
        config["static_lateral_forces"] = [float(x) for x in (static_lateral_forces if static_lateral_forces is not None
                                                              else np.zeros(n_wheels))]
        parameters = {**parameters, "lateral": 1}
    extra = {}
    with tempfile.TemporaryDirectory(prefix="greens_") as tmp:
        if ship_greens:
            extra["greens"] = _greens_for(parameters, n_wheels, Path(tmp), roll_outputs or lateral)
        dt = parameters["solver.dt"]
        units = rail_units(n_wheels, substeps, lateral)
        units.update(own_table_units("own", n_wheels, M, substeps))
        return build_fmu("CurvedRailTrack", config, out_dir, units, True, extra,
                         {"startTime": 0.0, "stopTime": stop_time, "stepSize": dt * max(1, substeps)})


def _greens_for(parameters: dict, n_wheels: int, folder: Path, roll: bool = False) -> Path:
    """Compute (or take from the user cache) the rail's Green's function tables for these
    parameters and put them, with the fits of the kernels' tails, into ``folder`` (to ship in an
    FMU's resources/greens): every table the engine reads (contact, twist, the observation
    points'), so that the FMU computes nothing at instantiation. Tables computed here are kept in
    the user cache as well, so that the next build of the same track (another vehicle, another
    coupling) takes them from there."""
    from curvedrail.models.track_model import TrackUnderTrain

    model = TrackUnderTrain(parameters, n_wheels, cache_dirs=[None, folder], roll=roll)
    tables = [model.table, model.obs_table, model.roll_table] + [o.table for o in model.lateral_observers]
    tail = model.conv.tail_file
    files = [Path(t.info["cache"]) for t in tables if t is not None] + ([tail] if tail is not None and tail.exists() else [])
    for f in files:                                   # copy what came from the user cache too
        if f.parent != folder:
            shutil.copy2(f, folder / f.name)
    return folder


# ----------------------------------------------------------------------------------------------
# The contact-in-track form: CurvedRailTrackContact.fmu (rail + contact + roughness) and
# MetroTrainContact.fmu (the train without contact)
# ----------------------------------------------------------------------------------------------
def form_of(case: dict) -> str:
    """[coupling] form: 'force' (rail: forces in, displacements out; the default) or 'contact'
    (the rail holds the contact: wheel motion in, forces out)."""
    form = case.get("coupling", {}).get("form", "force")
    if form not in cases.FORMS:
        raise cases.ParameterError(f"coupling.form = {form!r} is invalid: must be one of {list(cases.FORMS)}")
    return form


def rail_contact_parameters_from_case(case: dict, wheel_positions, static_loads) -> dict:
    """Flat parameters of CurvedRailTrackContact: the rail's (as the force form), the static wheel
    loads and the contact and roughness values of the vehicle FMU."""
    from curvedrail.models.contact_track import CONTACT_PARAMETERS
    p = rail_parameters_from_case(case, wheel_positions)
    if any(p.pop(f"wheel.e[{i}]") != 0.0 for i in range(1, len(wheel_positions) + 1)):
        raise cases.ParameterError("train.contact_offset_m is invalid with coupling.form = 'contact': must be 0 "
                                   "(eccentric contact is offered in the force form only)")
    p.update({f"wheel.F_static[{i}]": float(F) for i, F in enumerate(static_loads, start=1)})
    veh, _ = vehicle_parameters_from_case(case)
    p.update({spec.name: veh[spec.name] for spec in CONTACT_PARAMETERS})
    return p


def contact_rail_units(n_wheels: int, lateral: bool = False) -> dict[str, str]:
    from curvedrail.models.contact_track import CONTACT_PARAMETERS
    from curvedrail.models.track_model import LATERAL_PARAMETERS, RAIL_PARAMETERS

    units = {p.name: p.unit for p in RAIL_PARAMETERS + (LATERAL_PARAMETERS if lateral else ()) if not p.integer}
    if lateral:
        units.update({"obs.uy": "m", "obs.vy": "m/s", "obs.ay": "m/s2"})
        units.update({f"{x}[{i}]": u for i in range(1, n_wheels + 1) for x, u in (("Fy", "N"), ("uy", "m"), ("phi", "rad"))})
    units.update({p.name: p.unit for p in CONTACT_PARAMETERS if p.kind == "real"})
    for i in range(1, n_wheels + 1):
        units.update({f"z_wheel[{i}]": "m", f"v_wheel[{i}]": "m/s", f"F[{i}]": "N", f"F_end[{i}]": "N",
                      f"u[{i}]": "m", f"v[{i}]": "m/s", f"contact_lost[{i}]": "1", f"wheel.s0[{i}]": "m",
                      f"wheel.F_static[{i}]": "N"})
    units.update({"obs.u": "m", "obs.v": "m/s", "obs.a": "m/s2"})
    return units


def contact_vehicle_units(n_cars: int) -> dict[str, str]:
    from curvedrail.models.train_model import TRAIN_PARAMETERS

    units = {p.name: p.unit for p in TRAIN_PARAMETERS if p.kind == "real"}
    for i in range(1, 4 * n_cars + 1):
        units.update({f"F[{i}]": "N", f"z_wheel[{i}]": "m", f"v_wheel[{i}]": "m/s"})
    for k in range(1, n_cars + 1):
        units.update({f"car[{k}].a_carbody": "m/s2", f"car[{k}].a_pitch": "rad/s2"})
        for j in (1, 2):
            units.update({f"car[{k}].bogie[{j}].a": "m/s2", f"car[{k}].bogie[{j}].a_pitch": "rad/s2"})
    return units


def _roughness_file_resource(p: dict, extra: dict):
    """A roughness file (type 'file') goes into the FMU's resources; the parameter names it there."""
    if p.get("roughness.type") == cases.ROUGHNESS_TYPES["file"] and p.get("roughness.file"):
        src = Path(p["roughness.file"])
        extra[src.name] = src
        p["roughness.file"] = src.name


def build_contact_fmus(case: dict, out_dir: Path, ship_greens: bool = True) -> dict[str, Path]:
    """DIR/CurvedRailTrackContact.fmu and DIR/MetroTrainContact.fmu for the case (the contact-in-track
    form); returns {'rail': path, 'vehicle': path}."""
    from curvedrail.vehicle import VehicleModel
    model = VehicleModel(cases.train_from(case))
    s0 = model.wheel_positions(cases.front_position(case))
    n = len(s0)
    p = rail_contact_parameters_from_case(case, s0, model.static_wheel_loads())
    dt = p["solver.dt"]
    K = max(1, substeps_of(case))
    experiment = {"startTime": 0.0, "stopTime": 1.0, "stepSize": dt * K}
    extra = {}
    _roughness_file_resource(p, extra)
    with tempfile.TemporaryDirectory(prefix="greens_") as tmp:
        if ship_greens:
            extra["greens"] = _greens_for(p, n, Path(tmp))
        rail = build_fmu("CurvedRailTrackContact", {"n_wheels": n, "parameters": p}, out_dir, contact_rail_units(n),
                         True, extra, experiment)
    pv, n_cars = vehicle_parameters_from_case(case)     # its roughness values are not used
    vehicle = build_fmu("MetroTrainContact", {"n_cars": n_cars, "parameters": pv}, out_dir,
                        contact_vehicle_units(n_cars), True, None, experiment)
    return {"rail": rail, "vehicle": vehicle}


def rail_parameters_from_case(case: dict, wheel_positions) -> dict:
    """Flat rail-FMU parameters from a case's track, train speed, observation point and solver."""
    from curvedrail.models.track_model import rail_defaults
    track = cases.track_from(case)
    r, sup = track.rail, track.support
    p = rail_defaults(len(wheel_positions), wheel_positions)
    p.update({"track.spacing": track.spacing, "track.curvature": track.curvature,
              "rail.E": r.E, "rail.nu": r.nu, "rail.rho": r.rho, "rail.A": r.A, "rail.I": r.I,
              "rail.I_lat": r.I_lat, "rail.J": r.J, "rail.I_w": r.I_w, "rail.shear_coef": r.shear_coef,
              "rail.e_sc": r.e_sc, "rail.I_p": r.I_p, "rail.loss_factor": r.loss_factor,
              "rail.loss_frequency": r.loss_frequency, "pad.width": sup.pad_width})
    pad = sup.pad
    if type(pad).__name__ == "Kelvin":
        p.update({"pad.model": 0, "pad.k": pad.k, "pad.c": pad.c})
    elif type(pad).__name__ == "Zener":
        p.update({"pad.model": 1, "pad.k": pad.k, "pad.eta_max": pad.eta_max, "pad.f_peak": pad.f_peak})
    else:
        raise cases.ParameterError("track.support.pad.model = 'hysteretic' is invalid for the FMU: it is not causal")
    if type(sup).__name__ == "DoubleLayer":
        if type(sup.ballast).__name__ != "Kelvin":
            raise cases.ParameterError("track.support.ballast.model is invalid for the FMU: must be 'kelvin'")
        p.update({"support.type": 1, "sleeper.mass": sup.sleeper_mass, "ballast.k": sup.ballast.k,
                  "ballast.c": sup.ballast.c})
    tr = case.get("train", {})
    sim = case.get("simulation", {})
    p["speed"] = float(tr.get("speed_m_per_s", p["speed"]))
    p["obs.s"] = float(case.get("observation", {}).get("position_m", p["obs.s"]))
    p["obs.contact_patch"] = case.get("observation", {}).get("contact_patch_m", p["obs.contact_patch"])
    p["solver.dt"] = float(sim.get("dt_s", p["solver.dt"]))
    p["solver.tol"] = float(sim.get("tol", p["solver.tol"]))
    e = float(tr.get("contact_offset_m", 0.0))     # eccentric contact, the same for every wheel
    for i in range(1, len(wheel_positions) + 1):
        p[f"wheel.e[{i}]"] = e
    if lateral_of(case):                          # the rail in both planes: its section and fasteners
        t3 = cases.track3d_from(case)
        sec, ls = t3.section, t3.support
        p.update({"rail.lateral_shear_coef": sec.shear_coef, "rail.head_height": sec.z_head,
                  "rail.foot_height": sec.z_foot, "support.lateral_k": ls.lateral.k, "support.lateral_c": ls.lateral.c,
                  "support.longitudinal_k": ls.longitudinal.k, "support.longitudinal_c": ls.longitudinal.c})
        if ls.ballast is not None:
            p.update({"ballast.lateral_k": ls.ballast.k, "ballast.lateral_c": ls.ballast.c})
    return p


# ----------------------------------------------------------------------------------------------
# The vehicle FMU
# ----------------------------------------------------------------------------------------------
def vehicle_parameters_from_case(case: dict) -> tuple[dict, int]:
    """Flat vehicle-FMU parameters and the number of cars from a case's [train] and [roughness]."""
    from curvedrail.models.train_model import train_defaults
    from curvedrail.vehicle import metro_car
    tr, rough = case.get("train", {}), case.get("roughness", {})
    kinds = str(tr.get("cars", "TMTMMT"))
    p = train_defaults()
    car = metro_car("T", float(tr.get("axle_load_N", 140e3)))
    p.update({"car.mass_payload": car.payload_mass_kg, "car.inertia_payload": car.payload_pitch_inertia_kgm2})
    p["speed"] = float(tr.get("speed_m_per_s", p["speed"]))
    p["s_front"] = cases.front_position(case)
    kind = str(rough.get("type", "none"))
    if kind not in cases.ROUGHNESS_TYPES:
        raise cases.ParameterError(f"roughness.type = {kind!r} is invalid: must be one of {sorted(cases.ROUGHNESS_TYPES)}")
    p["roughness.type"] = cases.ROUGHNESS_TYPES[kind]
    for key, name in (("seed", "roughness.seed"), ("scale", "roughness.scale"), ("length_m", "roughness.length"),
                      ("dx_m", "roughness.dx"), ("fra_class", "roughness.fra_class"), ("file", "roughness.file")):
        if key in rough:
            p[name] = rough[key]
    return p, len(kinds)


def vehicle_units(n_cars: int, substeps: int = 0) -> dict[str, str]:
    from curvedrail.models.train_model import TRAIN_PARAMETERS

    units = {p.name: p.unit for p in TRAIN_PARAMETERS if p.kind == "real"}
    for i in range(1, 4 * n_cars + 1):
        units.update({f"u_rail[{i}]": "m", f"v_rail[{i}]": "m/s", f"u_rail_free[{i}]": "m", f"C_rail[{i}]": "m/N",
                      f"F[{i}]": "N", f"F_mean[{i}]": "N", f"z_wheel[{i}]": "m", f"contact_lost[{i}]": "1"})
    for k in range(1, n_cars + 1):
        units.update({f"car[{k}].a_carbody": "m/s2", f"car[{k}].a_pitch": "rad/s2"})
        for j in (1, 2):
            units.update({f"car[{k}].bogie[{j}].a": "m/s2", f"car[{k}].bogie[{j}].a_pitch": "rad/s2"})
    units.update(substep_units({"u_rail_free_sub": "m", "F_sub": "N"}, {"C_rail_sub": "m/N"}, 4 * n_cars, substeps))
    return units


def build_vehicle_fmu(case: dict, out_dir: Path, stop_time: float = 1.0) -> Path:
    """MetroTrain.fmu for the case's train; a roughness file (type 'file') is shipped inside."""
    p, n_cars = vehicle_parameters_from_case(case)
    extra = {}
    _roughness_file_resource(p, extra)
    K = substeps_of(case) if master_variables_of(case) else 0
    dt_rail = float(case.get("simulation", {}).get("dt_s", 1e-4))
    dt = dt_rail * max(1, substeps_of(case))
    if K:
        M = own_table_rows(cases.track_from(case).spacing, p["speed"], dt_rail)
    else:
        M = 0
    # The vehicle's outputs (forces, accelerations) depend on its rail inputs only through the
    # step, not directly at one instant: no direct feedthrough.
    units = vehicle_units(n_cars, K)
    units.update(own_table_units("rail_own", 4 * n_cars, M, K))
    config = {"n_cars": n_cars, "parameters": p, "substeps": K, "own_table_rows": M}
    if lateral_of(case):             # the lateral outputs Fy[i]: the quasi-static curving forces
        from curvedrail.models.train_model import CURVING_PARAMETERS
        config.update({"lateral": True, "curving": curving_parameters(case)})
        units.update({spec.name: spec.unit for spec in CURVING_PARAMETERS})
        units.update({f"Fy[{i}]": "N" for i in range(1, 4 * n_cars + 1)})
    return build_fmu("MetroTrain", config, out_dir, units, True, extra,
                     {"startTime": 0.0, "stopTime": stop_time, "stepSize": dt})


def substeps_of(case: dict) -> int:
    """simulation.substeps: the communication step in internal steps of the rail (0: one, without
    the substep interface)."""
    K = case.get("simulation", {}).get("substeps", 0)
    if not (isinstance(K, int) and not isinstance(K, bool) and 0 <= K <= 16):
        raise cases.ParameterError(f"simulation.substeps = {K!r} is invalid: must be a whole number in [0, 16]")
    return K


def lateral_of(case: dict) -> bool:
    """``[fmu] lateral`` (default false): the rail FMU in both planes (inputs Fy[i], outputs uy[i],
    phi[i]; docs/physics-lateral.md), its Fy[i] starting at the quasi-static curving forces
    (curving_forces)."""
    value = case.get("fmu", {}).get("lateral", False)
    if not isinstance(value, bool):
        raise cases.ParameterError(f"fmu.lateral = {value!r} is invalid: must be true or false")
    return value


def curving_parameters(case: dict) -> dict:
    """The vehicle FMU's curving parameters (curvedrail.models.train_model.CURVING_PARAMETERS) of a case:
    the curvature of its track, ``[track] cant_m`` (default 0) and ``rail_distance_m`` (1.5)."""
    t = case.get("track", {})
    R = cases.track_from(case).radius
    return {"track.curvature": 0.0 if math.isinf(R) else 1.0 / R, "track.cant": float(t.get("cant_m", 0.0)),
            "track.rail_distance": float(t.get("rail_distance_m", RAIL_DISTANCE_M))}


def curving_forces(case: dict, static_loads):
    """(Y_i in N, a_nc in m/s², cant deficiency in m): the quasi-static lateral force of each
    wheel on the rail (curvedrail.vehicle.curving: Y_i = Q_i a_nc/g, a_nc = V²/R − g h_t/s) from the
    case's speed, radius, ``[track] cant_m`` (default 0) and ``rail_distance_m`` (default 1.5)."""
    from curvedrail.vehicle import curving
    c = curving_parameters(case)
    k = c["track.curvature"]
    R = math.inf if k == 0.0 else 1.0 / k
    V = float(case.get("train", {}).get("speed_m_per_s", 50 / 3.6))
    h, s = c["track.cant"], c["track.rail_distance"]
    return (curving.quasi_static_lateral_forces(static_loads, V, R, h, s), curving.non_compensated_acceleration(V, R, h, s),
            curving.cant_deficiency(V, R, h, s))


def master_variables_of(case: dict) -> bool:
    """``[fmu] master_variables`` (default true): build the variables that only this project's
    master uses: the substep interface (F_sub, u_sub, u_free_sub, C_sub, ... of simulation.substeps)
    and the own-kernel tables (own.C[p,l] of the rail, rail_own.C[p,l] of the vehicle). False: FMUs
    for other masters, without them (the rail steps any multiple of solver.dt with the force held
    over the step; the variable counts are in docs/fmus.md)."""
    value = case.get("fmu", {}).get("master_variables", True)
    if not isinstance(value, bool):
        raise cases.ParameterError(f"[fmu] master_variables = {value!r} is invalid: must be true or false")
    return value


# ----------------------------------------------------------------------------------------------
# What a build depends on, its lattice, the contact form's contract, the input checks of a build
# ----------------------------------------------------------------------------------------------
def stamp(case: dict, models=("CurvedRailTrack", "MetroTrain")) -> str:
    """What a build depends on: the case's tables, the versions and the FMUs' own source files."""
    import curvedrail

    from ..output import results

    keys = ("track", "train", "roughness", "observation", "simulation", "fmu")
    h = hashlib.sha256(json.dumps({k: case.get(k) for k in keys}, sort_keys=True, default=str).encode())
    h.update(json.dumps(results.versions(), sort_keys=True).encode())
    sources = sorted(Path(curvedrail.__file__).parent.rglob("*.py"))
    sources += [entry_script(m) for m in (*models, "curvedrail_fmi")]
    for src in sources:
        h.update(src.read_bytes())
    return h.hexdigest()[:16]


def lattice_step(case: dict, h: float) -> float:
    """The communication step actually used: the rail's lattice step d/(M V) closest to h (M a
    whole number: every wheel moves one lattice spacing per step, see curvedrail.greens), so any
    speed works with any requested step; the difference is reported in results.json."""
    from curvedrail.greens import lattice

    V = float(case.get("train", {}).get("speed_m_per_s", 50 / 3.6))
    d = float(case.get("track", {}).get("spacing_m", 0.625))
    return lattice(d, V, h)[2]


def contact_connections(n: int, algorithm: str) -> list:
    """The wiring of the contact form (railcosim.jobs.contact_form's module docstring): Connections of
    railcosim.coupling.master."""
    from ..coupling.master import Connection

    force = "F_end" if algorithm == "jacobi" else "F"
    con = []
    for i in range(1, n + 1):
        con += [Connection("vehicle", f"z_wheel[{i}]", "rail", f"z_wheel[{i}]"),
                Connection("vehicle", f"v_wheel[{i}]", "rail", f"v_wheel[{i}]"),
                Connection("rail", f"{force}[{i}]", "vehicle", f"F[{i}]")]
    return con


def contact_steps(case: dict, step: float | None = None) -> tuple[float, float]:
    """(internal step, communication step) in s, both on the rail's lattice (see lattice_step)."""
    sim, cpl = case.get("simulation", {}), case.get("coupling", {})
    dt = float(sim.get("dt_s", 1e-4))
    h = float(step if step is not None else cpl.get("step_s", dt))
    for name, x in (("simulation.dt_s", dt), ("coupling.step_s", h)):
        if not (math.isfinite(x) and x > 0):
            raise cases.ParameterError(f"{name} = {x!r} is invalid: must be > 0 (finite, s)")
    dt = lattice_step(case, min(dt, h))
    K = max(1, round(h / dt))
    return dt, K * dt


def check_fmu_inputs(case: dict) -> None:
    """What the FMU build takes from the case, checked by the FMUs' own parameter checks
    (curvedrail.models.track_model, curvedrail.models.train_model), cheaply: no Green's function is computed.
    The roughness file must exist and hold the CSV columns."""
    from curvedrail.models import train_model
    from curvedrail.models import track_model
    from curvedrail.vehicle import VehicleModel

    from curvedrail import _validate as v

    if cases.track_kind(case) != "periodic":
        raise cases.ParameterError("[track] kind = 'finite' is invalid for the FMUs: must be 'periodic' "
                             "(a finite beam has receptance and moving-load jobs only)")
    cases.check_track(case)
    model = VehicleModel(cases.train_from(case))
    cases.check_limits(case, ("train", "roughness"))
    with cases.case_names("train", "observation", "simulation", "roughness"):
        s0 = model.wheel_positions(cases.front_position(case))
        p = rail_parameters_from_case(case, s0)
        track_model.track_from_parameters(p)
        v.positive("speed_m_per_s", p["speed"])
        track_model.wheel_positions_from(p, len(s0))
        track_model.wheel_offsets_from(p, len(s0))
        v.finite("obs.s_m", p["obs.s"])
        v.in_range("obs.contact_patch_m", p["obs.contact_patch"], 0.0, p["track.spacing"] / 16.0)
        if lateral_of(case):           # the rail in both planes: its section, fasteners, curving forces
            if form_of(case) == "contact" and case.get("track", {}).get("rails", 1) != 2:
                raise cases.ParameterError("[fmu] lateral = true is invalid with [coupling] form = 'contact' on one rail: "
                                           "the contact form in both planes is built for both rails ([track] rails "
                                           "= 2) only; one rail in both planes runs in the force form")
            track_model.track3d_from_parameters(p)
            curving_forces(case, model.static_wheel_loads())
        veh, n_cars = vehicle_parameters_from_case(case)
        file = veh.get("roughness.file", "")
        params = train_model.validate(veh)
        train_model.train_from_parameters(params, n_cars)
    rough = case.get("roughness", {})
    if params["roughness.type"] in (1, 2, 3) and params["roughness.scale"] != 0.0:
        L, dx = params["roughness.length"], params["roughness.dx"]
        if not 4 * dx <= L <= cases.MAX_ROUGHNESS_SAMPLES * dx:
            raise cases.ParameterError(f"[roughness] length_m = {L!r} is invalid: must be in [4, {cases.MAX_ROUGHNESS_SAMPLES:g}] "
                                 f"times [roughness] dx_m = {dx!r}")
    if rough.get("type") == "file":
        cases.check_roughness_file(file)
