"""Processes that host our FMUs exit normally: 30 fresh host processes of each kind, every exit
code 0, with the compiled (numba) kernels on (the default).

Why: pythonfmu 0.7.0's binary writes into freed memory at process exit (its static
``shared_ptr<PyState>`` is destroyed by the C++ static destructors before the library's destructor
function resets it again; see fmu_src/curvedrail_fmi.py, ``release_pythonfmu_state_at_exit``).
That corrupted glibc's heap in some exits only, depending on the heap's history: before the fix,
a plain fmpy script aborted with "corrupted double-linked list" in 6 of 12 runs, and 20 of 20
with the same files once the fix was there but switched off (CURVEDRAIL_PYTHONFMU_EXIT_FIX=0,
which this test passes through to the hosts: set it to see the test fail).

Hosts, each a fresh interpreter that ends with its normal finalisation (no os._exit):
- plain fmpy, as fmpy's documentation shows: both FMUs coupled (Jacobi, 5e-4 s), instantiate,
  initialise, N_STEPS steps, terminate, freeInstance (fmpy's, which also unloads the library);
- libcosim (C++ master via libcosimpy): the SSP archive of both FMUs, N_STEPS steps.
Cost: about 2 s per process (imports, numba's start, initialisation), 2 processes at a time.
"""
import os
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor

import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
from fmu_builds import host_env, small_fmus  # noqa: E402

N_PROCESSES = 30
N_STEPS = 200
PARALLEL = 2

# Prepended to every host: its first atexit handler runs last of the Python ones, just before the
# C library's exit handlers. It reports, for each pythonfmu binary of ours still mapped, whether
# the static shared_ptr<PyState> is still set: if so, the C exit handlers destroy it and
# finalizePythonInterpreter then writes into the freed block (the defect). The symbol comes from
# the binary's ELF symbol table, the load address from /proc/self/maps. Deterministic, unlike
# the abort, which needs the freed block in one of glibc's bins and not another.
_PROBE = textwrap.dedent("""
    import atexit, ctypes, struct

    def _symbol(path, name):
        data = open(path, "rb").read()
        shoff, = struct.unpack_from("<Q", data, 0x28)
        shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
        secs = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
        for sh in secs:
            if sh[1] == 2:                                   # SHT_SYMTAB
                strtab = secs[sh[6]]
                for off in range(sh[4], sh[4] + sh[5], 24):
                    st_name, _, _, _, st_value, _ = struct.unpack_from("<IBBHQQ", data, off)
                    end = data.index(b"\\0", strtab[4] + st_name)
                    if data[strtab[4] + st_name:end] == name:
                        return st_value
        return None

    def _probe():
        bases = {}
        for line in open("/proc/self/maps"):
            f = line.split(None, 5)
            if len(f) == 6 and f[5].rstrip().endswith((os.sep + "CurvedRailTrack.so", os.sep + "MetroTrain.so")):
                bases.setdefault(f[5].rstrip(), int(f[0].split("-")[0], 16) - int(f[2], 16))
        held = 0
        for path, base in bases.items():
            where = _symbol(path, b"_ZN12_GLOBAL__N_17pyStateE")
            if where is not None and any(struct.unpack("<QQ", ctypes.string_at(base + where, 16))):
                held += 1
        print(f"PROBE: {len(bases)} mapped, {held} with pyState still set", flush=True)

    import os
    atexit.register(_probe)
""")

_FMPY_HOST = _PROBE + textwrap.dedent("""
    import sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    d, n = sys.argv[1], int(sys.argv[2])
    h = 5e-4                                       # the rail's internal step in this build
    fmus, vrs = {}, {}
    for name, file in (("rail", "CurvedRailTrack.fmu"), ("vehicle", "MetroTrain.fmu")):
        md = read_model_description(f"{d}/{file}")
        fmus[name] = FMU2Slave(guid=md.guid, unzipDirectory=extract(f"{d}/{file}"),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
    rail, veh = fmus["rail"], fmus["vehicle"]
    rv, vv = vrs["rail"], vrs["vehicle"]
    nw = sum(1 for k in rv if k.startswith("F["))
    F_out, F_in = [vv[f"F_mean[{i}]"] for i in range(1, nw + 1)], [rv[f"F[{i}]"] for i in range(1, nw + 1)]
    u_out, u_in = [rv[f"u[{i}]"] for i in range(1, nw + 1)], [vv[f"u_rail[{i}]"] for i in range(1, nw + 1)]
    for f in (rail, veh):
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
    rail.setReal(F_in, veh.getReal(F_out))
    rail.exitInitializationMode()
    veh.setReal(u_in, rail.getReal(u_out))
    veh.exitInitializationMode()
    for k in range(n):                             # Jacobi, fixed step
        F, u = veh.getReal(F_out), rail.getReal(u_out)
        rail.setReal(F_in, F)
        veh.setReal(u_in, u)
        rail.doStep(k * h, h)
        veh.doStep(k * h, h)
    assert all(abs(x) < 1e7 for x in veh.getReal(F_out) + rail.getReal(u_out))   # finite (Jacobi is not stable)
    for f in (rail, veh):
        f.terminate()
        f.freeInstance()                           # fmpy's: fmi2FreeInstance, then unloads the library
    import curvedrail_fmi                          # the FMUs' plumbing, imported by them
    print("RELEASED:", len(curvedrail_fmi._RELEASE_AT_EXIT), flush=True)
""")

_LIBCOSIM_HOST = _PROBE + textwrap.dedent("""
    import sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(sys.argv[1], int(sys.argv[2]))     # step in nanoseconds
    for k in range(int(sys.argv[3])):
        if not ex.step(1):
            sys.exit(f"step {k} failed")
    import curvedrail_fmi
    print("RELEASED:", len(curvedrail_fmi._RELEASE_AT_EXIT), flush=True)
""")


def _run_hosts(args, env):
    """Run the host N_PROCESSES times (the first alone: it may compile the kernels into the user
    cache), PARALLEL at a time; returns [(exit code, stdout, stderr tail)]."""
    def one(_):
        r = subprocess.run(args, capture_output=True, text=True, env=env, timeout=300)
        return r.returncode, r.stdout, r.stderr[-1500:]
    first = one(0)
    with ThreadPoolExecutor(PARALLEL) as pool:
        return [first] + list(pool.map(one, range(1, N_PROCESSES)))


def _check(results, kind):
    codes = [c for c, _, _ in results]
    counts = {c: codes.count(c) for c in sorted(set(codes))}
    print(f"{kind}: exit codes {counts} over {len(codes)} fresh processes")
    bad = [(c, err) for c, _, err in results if c != 0]
    assert not bad, f"{kind}: exit codes {counts}; first failure:\n{bad[0][1]}"
    # the fix engaged in every host: our binaries registered for the release at exit, and none
    # still holds its PyState when the C exit handlers start (the defect's precondition)
    fix = os.environ.get("CURVEDRAIL_PYTHONFMU_EXIT_FIX") != "0"
    probes = [out.split("PROBE:")[1].split("\n")[0].strip() for _, out, _ in results]
    print(f"{kind}: {probes[0]} (first host)")
    held = [p for p in probes if not p.endswith(" 0 with pyState still set")]
    assert not held, f"{kind}: {len(held)} of {len(probes)} hosts: {held[0]}"
    released = {out.split("RELEASED:")[1].split()[0] for _, out, _ in results}
    assert released == {"2" if fix else "0"}, released

def test_plain_fmpy_hosts_exit_normally(tmp_path_factory):
    fmus = small_fmus(tmp_path_factory)
    results = _run_hosts([sys.executable, "-c", _FMPY_HOST, str(fmus), str(N_STEPS)],
                         host_env(tmp_path_factory))
    _check(results, "plain fmpy")


def test_libcosim_hosts_exit_normally(tmp_path_factory):
    pytest.importorskip("libcosimpy")
    from railcosim.fmus import ssp

    fmus = small_fmus(tmp_path_factory)
    results = _run_hosts([sys.executable, "-c", _LIBCOSIM_HOST, str(fmus / ssp.ARCHIVE), str(int(5e-4 * 1e9)),
                          str(N_STEPS)], host_env(tmp_path_factory))
    _check(results, "libcosim")
