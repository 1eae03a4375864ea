"""Tests of the SSP archive (cosim/railcosim/fmus/ssp.py, written by build_fmus as DIR/CurvedRailCosim.ssp).

One 1-car case (4 wheels, ISO 3095 roughness, communication step 5e-4 s), built once per module
with a temporary Green's function cache. References independent of ssp.py: the FMUs' own model
descriptions (variables, causalities, start values set by the builder) and a second FMI master,
libcosim (C++, via libcosimpy), which loads the archive by itself (unzips it, reads the .ssd and
the .ssv parameter sets, resolves the FMUs, wires the connections, takes the step from the OSP
annotation) and runs it; its results are compared with our master (railcosim.coupling.master.Master,
algorithm 'jacobi', the same fixed step). libcosim runs in a subprocess: a crash must not take
the test session. libcosimpy takes step sizes in nanoseconds.

libcosim's initialisation differs from ours. It exchanges the connected values while every FMU is
in initialisation mode and then lets all leave it, so the vehicle leaves initialisation with the
rail's initialisation-mode output u = 0 (the rail computes its static deflection only when it
leaves initialisation). Our master lets the rail leave first (on the vehicle's F start values,
the static loads) and gives the vehicle the static deflection (4.3-4.7 mm here). Under libcosim
the vehicle thus starts in equilibrium on the undeflected rail and drops 4.5 mm onto it: the
wheels lose contact in the first step (a Hertz compression is only 0.09 mm at 70 kN). Initial
values for the vehicle's u_rail in the archive do not help: libcosim overwrites them with the
connected outputs during initialisation (test below). The comparison therefore runs our master
with libcosim's order (init_order = ['vehicle', 'rail']: the vehicle fed the rail's
initialisation-mode u); then the two masters do the same arithmetic and agree to round-off.

Conditioning. Jacobi coupling of this pair is unstable at practical steps (measured with our
master, 1-car case, correct start: the contact forces grow and the wheels lose contact within
0.1 s at h = 1e-4, 2e-4 and 5e-4 s; Gauss-Seidel with the rail's interface model, the project's
default, stays within 66-74 kN at 5e-4 s), and libcosim's start adds a 4.5 mm drop. Round-off
differences between the two processes (1e-16 relative after the first steps: BLAS in another
process and threads) therefore grow, measured: 1e-13 at 20 ms, 3e-7 at 75 ms, 2.5e-6 at 0.1 s,
order 1 at 0.15 s, and from run to run 30x more or less. The comparison covers the first 75 ms
(150 steps of 5e-4 s); the tolerance is the brief's 0.1 % of each signal's range over that window.
"""
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_builds import greens_cache

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
from fmpy import read_model_description  # noqa: E402

from railcosim import cases

from railcosim.fmus import ssp  # noqa: E402
from railcosim.fmi import Slave  # noqa: E402
from railcosim.jobs.build_fmus import build_fmus  # noqa: E402
from railcosim.coupling.master import Master, Recorder  # noqa: E402
from railcosim.jobs.simulate import connections  # noqa: E402

from libcosim_host import run_ssp  # noqa: E402

H, T_END, N = 5e-4, 0.075, 4
NS = {"ssd": ssp.SSD, "ssc": ssp.SSC, "ssv": ssp.SSV, "osp": ssp.OSP}
RAIL_OUT = [f"u[{i}]" for i in range(1, N + 1)] + [f"v[{i}]" for i in range(1, N + 1)] + ["obs.a"]
VEH_OUT = [f"F_mean[{i}]" for i in range(1, N + 1)] + [f"F[{i}]" for i in range(1, N + 1)] + \
    [f"z_wheel[{i}]" for i in range(1, N + 1)] + ["car[1].a_carbody"]


def small_case():
    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": -1.0})
    case["simulation"].update({"dt_s": H, "duration_s": T_END})
    case["roughness"] = {"type": "iso3095", "seed": 3, "length_m": 20.0}
    return case


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    cache = greens_cache(tmp_path_factory)
    mp = pytest.MonkeyPatch()
    mp.setenv("CURVEDRAIL_CACHE", str(cache))
    out = tmp_path_factory.mktemp("fmus")
    paths = build_fmus(small_case(), out)
    yield out, paths
    mp.undo()


def run_libcosim(path, n_steps):
    rows, slaves = run_ssp(path, H, n_steps, [("rail", RAIL_OUT), ("vehicle", VEH_OUT)])
    assert slaves == ["rail", "vehicle"]
    return rows


def run_ours(paths, n_steps, init_order):
    rail, veh = Slave.load("rail", paths["rail"]), Slave.load("vehicle", paths["vehicle"])
    m = Master({"rail": rail, "vehicle": veh}, connections(rail, veh, N, False), order=["vehicle", "rail"],
               init_order=init_order, algorithm="jacobi", step=H)
    rec = Recorder([("rail", x) for x in RAIL_OUT] + [("vehicle", x) for x in VEH_OUT])
    rep = m.run(n_steps * H, rec)
    assert rep.error is None, rep.error
    r = rec.result()
    return np.column_stack([r[f"rail.{x}"] for x in RAIL_OUT] + [r[f"vehicle.{x}"] for x in VEH_OUT])


# ----------------------------------------------------------------------------------------------
def test_build_fmus_writes_the_archive(built):
    out, paths = built
    path = out / ssp.ARCHIVE
    assert path.is_file()
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        assert {"SystemStructure.ssd", "resources/CurvedRailTrack.fmu", "resources/MetroTrain.fmu",
                "resources/rail.ssv", "resources/vehicle.ssv"} <= names
        # the FMUs inside are the built ones, byte for byte
        for k in ("rail", "vehicle"):
            assert z.read(f"resources/{Path(paths[k]).name}") == Path(paths[k]).read_bytes()
        ssd = ET.fromstring(z.read("SystemStructure.ssd"))
        ssv = {k: ET.fromstring(z.read(f"resources/{k}.ssv")) for k in ("rail", "vehicle")}
    assert ssd.tag == f"{{{ssp.SSD}}}SystemStructureDescription" and ssd.get("version") == "1.0"
    md = {k: read_model_description(str(paths[k])) for k in ("rail", "vehicle")}
    var = {k: {v.name: v for v in md[k].modelVariables} for k in md}
    comps = {c.get("name"): c for c in ssd.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert set(comps) == {"rail", "vehicle"}
    for k, c in comps.items():
        assert c.get("source") == f"resources/{Path(paths[k]).name}"
        for con in c.iterfind("ssd:Connectors/ssd:Connector", NS):   # every connector is a variable of the FMU
            assert var[k][con.get("name")].causality == con.get("kind")
        assert c.find("ssd:ParameterBindings/ssd:ParameterBinding", NS).get("source") == f"resources/{k}.ssv"
    links = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in ssd.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)}
    expect = set()
    for i in range(1, N + 1):
        expect |= {("vehicle", f"F_mean[{i}]", "rail", f"F[{i}]"), ("rail", f"u[{i}]", "vehicle", f"u_rail[{i}]"),
                   ("rail", f"v[{i}]", "vehicle", f"v_rail[{i}]")}
    assert links == expect
    alg = ssd.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(alg.get("baseStepSize")) == H
    assert float(ssd.find("ssd:DefaultExperiment", NS).get("stopTime")) == T_END
    # the parameter sets hold every parameter of each FMU with the value the builder gave it
    for k in ("rail", "vehicle"):
        got = {p.get("name"): p[0] for p in ssv[k].iterfind("ssv:Parameters/ssv:Parameter", NS)}
        params = [v for v in md[k].modelVariables if v.causality == "parameter"]
        assert set(got) == {v.name for v in params}
        for v in params:
            el = got[v.name]
            if v.type == "Real":
                assert el.tag == f"{{{ssp.SSV}}}Real"
                assert float(el.get("value")) == pytest.approx(float(v.start), rel=1e-15, abs=1e-300), v.name
            elif v.type == "Integer":
                assert int(el.get("value")) == int(v.start), v.name
            else:
                assert el.get("value") == (v.start or ""), v.name
    p_veh = {p.get("name"): p[0].get("value") for p in ssv["vehicle"].iterfind("ssv:Parameters/ssv:Parameter", NS)}
    assert float(p_veh["car.mass_payload"]) == pytest.approx(4 * 140e3 / 9.81 - 49.88e3, rel=1e-12)


def test_libcosim_runs_the_archive_as_our_master(built):
    out, paths = built
    n = int(round(T_END / H))
    y_lc = run_libcosim(out / ssp.ARCHIVE, n)
    y_ours = run_ours(paths, n, ["vehicle", "rail"])[1:]     # libcosim's observer: after each step
    assert y_lc.shape == y_ours.shape == (n, len(RAIL_OUT) + len(VEH_OUT))
    scale = np.ptp(y_ours, axis=0)
    err = np.abs(y_lc - y_ours).max(axis=0) / scale
    print(f"libcosim vs our master ({n} steps of {H:g} s, Jacobi): max difference {err.max():.2e} of the range")
    assert np.all(err < 1e-3)
    # this is the libcosim start: the vehicle left initialisation on u = 0 and drops onto the deflected rail
    iF = len(RAIL_OUT) + N
    assert np.all(y_lc[0, iF:iF + N] == 0.0)


def test_libcosim_initialisation_overwrites_initial_inputs(built, tmp_path):
    # our master's start (rail first) puts the vehicle in equilibrium on the static deflection
    out, paths = built
    ours = run_ours(paths, 4, ["rail", "vehicle"])
    u_static = ours[0, :N]
    assert np.all((u_static > 3e-3) & (u_static < 6e-3))
    iF = len(RAIL_OUT) + N
    assert np.all(ours[1:, iF:iF + N] > 30e3)          # the wheels stay on the rail (F near the 70 kN static load)
    # an archive that sets the vehicle's inputs u_rail[i] to the static deflection: libcosim
    # overwrites them with the rail's initialisation-mode outputs; the run is the same as without
    src = out / ssp.ARCHIVE
    dst = tmp_path / "init.ssp"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "resources/vehicle.ssv":
                ET.register_namespace("ssv", ssp.SSV)
                root = ET.fromstring(data)
                params = root.find("ssv:Parameters", NS)
                for i in range(N):
                    p = ET.SubElement(params, f"{{{ssp.SSV}}}Parameter", {"name": f"u_rail[{i + 1}]"})
                    ET.SubElement(p, f"{{{ssp.SSV}}}Real", {"value": repr(float(u_static[i]))})
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            zout.writestr(item, data)
    y_init = run_libcosim(dst, 4)
    y_plain = run_libcosim(src, 4)
    assert np.array_equal(y_init, y_plain)
    assert np.all(y_init[0, iF:iF + N] == 0.0)
