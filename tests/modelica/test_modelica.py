"""Tests of the Modelica package modelica/CurvedRailCosim against the Python vehicle model.

No Modelica simulator installs here (docs/modelica.md): pymoca 0.12 parses and
flattens the package into CasADi expressions, and this file turns them into an ODE and integrates
it with scipy. The Modelica Standard Library is not loaded: a stub of the unit types the package
uses (Modelica.Units.SI.*) is written to a temporary folder.

From the flattened DAE to an ODE (what a Modelica tool does, written out for this package):
1. parameters are evaluated numerically (bindings refer to other parameters; a binding of an
   array of components applies to each element);
2. algebraic variables defined by an equation linear in them with a constant coefficient
   (connections, forces, kinematics, the contact law) are eliminated by substitution;
3. what is left without derivatives are the constraints s_rel = flange_b.z - flange_a.z of the
   spring-dampers: their s_rel are not independent states (a Modelica tool finds this by index
   reduction); they are eliminated together with der(s_rel) = d/dt of the constraint;
4. the rest is linear in the derivatives of the 10 body states per car: x' = A^-1 b.
The initial equations (at rest, zero accelerations: static equilibrium) are solved by Newton's
method from a crude guess (every body 30 mm down), the ODE by scipy's DOP853 (rtol 1e-10).

References (independent of the Modelica code): the Python vehicle core, curvedrail.vehicle
(VehicleModel's matrices assembled from CarParams, its static_equilibrium, and the
ContactIntegrator / VehicleIntegrator, exact-exponential with Hertz remainder; its documented
accuracy: 2e-4 of the force range at h_max = 1e-4 s, 6.5e-4 with contact loss). It runs here with
h_max = 2.5e-5 s on the same inputs, which it takes linear over each 2.5e-5 s step (interpolation
error of the 69-280 Hz inputs below (w h)^2/8 < 2e-4 of their amplitude). Tolerance of the
dynamic comparisons: 0.1 % of the contact-force range (the brief's figure; the sum of the two
integrators' errors is well below it). Static equilibrium: 1e-9 relative (two Newton solutions
of the same equations to round-off).

pymoca work-arounds in the package (valid Modelica, documented there): element-wise operators
(.*, ./, .^) in the components' equations (pymoca maps '*' between two arrays -- the same scalar
equation seen through an array of components -- to a matrix product); the contact force with
max() instead of an if-expression (pymoca's if_else does not vectorise over arrays of
components); arrays of variables declared as Real with `each unit` (pymoca drops the array
dimensions of components of derived types such as Modelica.Units.SI.Position); MetroCar's four
wheel interfaces as scalar components (pymoca mis-indexes arrays nested in arrays of
components); explicit connect statements (none in for loops). pymoca 0.12 with CasADi >= 3.6
also lacks MX.__div__: the test aliases it to __truediv__.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

ca = pytest.importorskip("casadi")
pytest.importorskip("pymoca")
from pymoca.backends.casadi.api import transfer_model  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from curvedrail.vehicle import TrainParams, VehicleIntegrator, VehicleModel, metro_car  # noqa: E402

if not hasattr(ca.MX, "__div__"):       # pymoca 0.12 calls the Python 2 name of '/'
    ca.MX.__div__ = ca.MX.__truediv__

PACKAGE = Path(__file__).resolve().parents[2] / "modelica"
ROOT = PACKAGE / "CurvedRailCosim"
MSL_STUB = """
package Modelica "Stub of the unit types of the Modelica Standard Library used by CurvedRailCosim"
  package Units
    package SI
      type Position = Real(final quantity = "Length", final unit = "m");
      type Length = Real(final quantity = "Length", final unit = "m");
      type Radius = Length;
      type Angle = Real(final quantity = "Angle", final unit = "rad");
      type Velocity = Real(final quantity = "Velocity", final unit = "m/s");
      type AngularVelocity = Real(final quantity = "AngularVelocity", final unit = "rad/s");
      type Acceleration = Real(final quantity = "Acceleration", final unit = "m/s2");
      type AngularAcceleration = Real(final quantity = "AngularAcceleration", final unit = "rad/s2");
      type Mass = Real(final quantity = "Mass", final unit = "kg", min = 0);
      type MomentOfInertia = Real(final quantity = "MomentOfInertia", final unit = "kg.m2");
      type Force = Real(final quantity = "Force", final unit = "N");
      type TranslationalSpringConstant = Real(final quantity = "TranslationalSpringConstant", final unit = "N/m");
      type TranslationalDampingConstant = Real(final quantity = "TranslationalDampingConstant", final unit = "N.s/m");
      type Time = Real(final quantity = "Time", final unit = "s");
      type Frequency = Real(final quantity = "Frequency", final unit = "Hz");
    end SI;
  end Units;
end Modelica;
"""
OPTS = {"check_balanced": False, "expand_vectors": False, "replace_constant_values": True,
        "replace_parameter_values": False, "replace_parameter_expressions": False, "expand_mx": True}
T_END, DT_OUT, H_PY = 0.2, 5e-4, 2.5e-5
TOL_DYN = 1e-3


# ----------------------------------------------------------------------------------------------
# flattened Modelica -> ODE
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def stub(tmp_path_factory):
    d = tmp_path_factory.mktemp("msl_stub")
    (d / "Modelica.mo").write_text(MSL_STUB)
    return d


def flatten(name, stub, overrides=None):
    m = transfer_model(str(PACKAGE), name, dict(OPTS, library_folders=[str(stub)]))
    for p in m.parameters:
        if overrides and p.symbol.name() in overrides:
            p.value = overrides[p.symbol.name()]
    return m


def parameter_values(m):
    """Numeric values of the parameters, in the order of m.parameters."""
    vals, todo = {}, list(m.parameters)
    while todo:
        left = []
        for p in todo:
            shape, v = p.symbol.shape, p.value
            items = v if isinstance(v, list) else [v]
            deps = list({d.name(): d for it in items if isinstance(it, ca.MX) for d in ca.symvar(it)}.values())
            if any(d.name() not in vals for d in deps):
                left.append(p)
                continue
            out = []
            for it in items:
                if isinstance(it, ca.MX):
                    it = np.array(ca.Function("p", deps, [it])(*[vals[d.name()] for d in deps]), float)
                out.append(np.asarray(it, float))
            if isinstance(v, list):      # array binding {...}; of an array of components: each element
                arr = np.array([np.ravel(o)[0] for o in out])
                arr = arr.reshape(1, -1) if shape[1] == arr.size else arr.reshape(-1, 1)
            else:
                arr = out[0].reshape(-1, 1) if out[0].size == shape[0] else out[0]
            vals[p.symbol.name()] = np.array(np.broadcast_to(arr, shape), float)
        if len(left) == len(todo):
            raise ValueError(f"cannot evaluate parameters {[p.symbol.name() for p in left]}")
        todo = left
    return [vals[p.symbol.name()] for p in m.parameters]


def _scalar_names(v):
    r, c = v.symbol.shape
    n = v.symbol.name()
    if r * c == 1:
        return [n]
    if c == 1:
        return [f"{n}[{i + 1}]" for i in range(r)]
    return [f"{n}[{i % r + 1},{i // r + 1}]" for i in range(r * c)]


class FlatODE:
    """x' = f(x, t) of the independent states of a flattened model, its initial residual g(x, t0)
    and output expressions out(x, t) of named algebraic variables."""

    def __init__(self, m):
        groups = (m.der_states, m.states, m.alg_states)
        sx = [[ca.SX.sym(v.symbol.name(), *v.symbol.shape) for v in g] for g in groups]
        names = [[n for v in g for n in _scalar_names(v)] for g in groups]
        R = ca.vertcat(*[ca.vec(e) for e in m.equations])
        I = ca.vertcat(*[ca.vec(e) for e in m.initial_equations])
        psyms = [p.symbol for p in m.parameters]
        R, I = ca.substitute([R, I], psyms, [ca.MX(ca.DM(v)) for v in parameter_values(m)])
        fn = ca.Function("dae", [v.symbol for g in groups for v in g] + [m.time], [R, I])
        t = ca.SX.sym("t")
        R, I = fn(*[s for g in sx for s in g], t)
        xd_l, x_l, y_l = [list(ca.vertsplit(ca.vertcat(*[ca.vec(s) for s in g]))) if g else [] for g in sx]
        eqs, ieqs = [R[i] for i in range(R.shape[0])], [I[i] for i in range(I.shape[0])]
        self.n_equations, self.n_unknowns = len(eqs), len(xd_l) + len(y_l)
        unknown = {str(v): n for v, n in zip(y_l, names[2])}
        outputs = {}
        # 2. algebraic variables defined explicitly
        def subst(items, v, expr):
            return list(ca.vertsplit(ca.substitute(ca.vertcat(*items), v, expr))) if items else []

        while True:
            hit = None
            for k, e in enumerate(eqs):
                for v in ca.symvar(e):
                    if str(v) in unknown:
                        c = ca.jacobian(e, v)
                        if c.is_constant() and float(ca.evalf(c)) != 0.0:
                            hit = k, v, -ca.substitute(e, v, ca.SX(0)) / c
                            break
                if hit:
                    break
            if hit is None:
                break
            k, v, expr = hit
            del eqs[k]
            eqs, ieqs = subst(eqs, v, expr), subst(ieqs, v, expr)
            keys = list(outputs)
            outputs = dict(zip(keys, subst([outputs[n] for n in keys], v, expr)))
            outputs[unknown.pop(str(v))] = expr
        assert not unknown, f"algebraic variables left: {sorted(unknown.values())}"
        # 3. constraints between states (spring-damper extensions): eliminate s and der(s)
        xd_all, x_all = ca.vertcat(*xd_l), ca.vertcat(*x_l)
        kinematic = set()     # states v with an equation der(v) = f(no other derivative)
        for e in eqs:
            d = [j for j, v in enumerate(xd_l) if ca.depends_on(e, v)]
            if len(d) == 1:
                kinematic.add(d[0])
        dummy = []
        while True:
            hit = None
            for k, e in enumerate(eqs):
                if ca.depends_on(e, xd_all):
                    continue
                for j, v in enumerate(x_l):
                    if j in kinematic or j in dummy or not ca.depends_on(e, v):
                        continue
                    c = ca.jacobian(e, v)
                    if c.is_constant() and float(ca.evalf(c)) != 0.0:
                        hit = k, j, -ca.substitute(e, v, ca.SX(0)) / c
                        break
                if hit:
                    break
            if hit is None:
                break
            k, j, expr = hit
            del eqs[k]
            dexpr = ca.jtimes(expr, x_all, xd_all) + ca.jacobian(expr, t)

            def sub(q):
                return ca.substitute(ca.substitute(q, xd_l[j], dexpr), x_l[j], expr)
            eqs, ieqs = [sub(q) for q in eqs], [sub(q) for q in ieqs]
            outputs = {n: sub(q) for n, q in outputs.items()}
            dummy.append(j)
        keep = [j for j in range(len(x_l)) if j not in dummy]
        self.state_names = [names[1][j] for j in keep]
        self.dummy_names = [names[1][j] for j in dummy]
        x, xd = ca.vertcat(*[x_l[j] for j in keep]), ca.vertcat(*[xd_l[j] for j in keep])
        E = ca.vertcat(*eqs)
        assert E.shape[0] == x.shape[0], f"{E.shape[0]} equations for {x.shape[0]} states"
        A = ca.jacobian(E, xd)
        assert not ca.depends_on(A, xd)
        rhs = ca.solve(A, -ca.substitute(E, xd, ca.SX.zeros(xd.shape)))
        self.f = ca.Function("f", [x, t], [rhs])
        self.g = ca.Function("g", [x, t], [ca.substitute(ca.vertcat(*ieqs), xd, rhs)])
        self._x, self._xd, self._t, self._rhs, self._out = x, xd, t, rhs, outputs

    def output_function(self, names):
        exprs = [ca.substitute(self._out[n], self._xd, self._rhs) for n in names]
        return ca.Function("out", [self._x, self._t], [ca.vertcat(*exprs)])

    def initial_state(self, t0=0.0, guess_down=0.03):
        x = ca.SX.sym("x", self._x.shape[0])
        rf = ca.rootfinder("rf", "newton", {"x": x, "g": self.g(x, t0)}, {"abstol": 1e-12})
        guess = [guess_down if re.search(r"\.z(\[\d+\])?$", n) else 0.0 for n in self.state_names]
        x0 = np.array(rf(guess, []), float).ravel()
        assert np.max(np.abs(np.array(self.g(x0, t0)))) < 1e-6
        return x0

    def simulate(self, t_eval, outputs):
        x0 = self.initial_state(float(t_eval[0]))
        f = self.f

        def rhs(t, x):
            return np.array(f(x, t)).ravel()
        sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), x0, method="DOP853", t_eval=t_eval, rtol=1e-10,
                        atol=1e-13, max_step=1e-4)
        assert sol.success, sol.message
        out = self.output_function(outputs)
        return x0, np.array([np.array(out(sol.y[:, k], t)).ravel() for k, t in enumerate(sol.t)])


# ----------------------------------------------------------------------------------------------
# Python reference
# ----------------------------------------------------------------------------------------------
def python_forces(n_cars, u_fn, r_fn, t_eval, h=H_PY):
    """Contact forces (N) of the Python core at t_eval; u_fn(t), r_fn(t): per-wheel arrays."""
    model = VehicleModel(TrainParams(cars=(metro_car("T"),) * n_cars))
    itg = VehicleIntegrator(model, u_fn(0.0), r_fn(0.0), h_max=h)
    every = int(round(DT_OUT / h))
    out, t = [itg.F.copy()], 0.0
    for k in range(1, (len(t_eval) - 1) * every + 1):
        t1 = k * h
        itg.advance(h, u_fn(t), u_fn(t1), r_fn(t), r_fn(t1))
        t = t1
        if k % every == 0:
            out.append(itg.F.copy())
    return model, itg, np.array(out)


def sinus_roughness(model, amplitude, wavelength, speed=50 / 3.6, s_front=0.0):
    return lambda t: amplitude * np.sin(2 * np.pi * model.wheel_positions(s_front + speed * t) / wavelength)


# ----------------------------------------------------------------------------------------------
# package structure (Modelica Standard Library conventions)
# ----------------------------------------------------------------------------------------------
def test_package_structure_one_class_per_file_within_order_descriptions():
    files = sorted(ROOT.rglob("*.mo"))
    assert len(files) >= 16
    for f in files:
        text = f.read_text()
        rel = f.relative_to(PACKAGE).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "package" else rel.parts
        within = ".".join(parts[:-1])
        assert re.match(rf"within {re.escape(within)};" if within else r"within;", text), f
        cls = parts[-1]
        heads = re.findall(r"^(?:partial )?(?:model|package|connector|block|record|type) (\w+)", text, re.M)
        assert heads == [cls], (f, heads)          # one class per file, named as the file
        assert re.search(rf"^end {cls};", text, re.M), f
        # every declaration (parameter, variable, component) has a description string
        body = text.split("\nequation")[0]
        for line in body.splitlines()[2:]:
            s = line.strip()
            if not s or s.startswith(("annotation", "end ", "//", "<", "extends", "initial equation")) or not s.endswith(";"):
                continue
            if re.match(r"^(parameter |constant |input |output |flow )*[A-Z][\w.]*(\[[^\]]*\])?(\([^;]*\))? \w+", s) or \
                    re.match(r"^(parameter |constant |input |output )*Real \w+", s):
                assert re.search(r'"[^"]+";$', s) or '"' in s, (f, s)
    for d in [ROOT] + [p for p in ROOT.rglob("*") if p.is_dir()]:
        order = (d / "package.order").read_text().split()
        members = sorted(p.stem for p in d.glob("*.mo") if p.name != "package.mo") + \
            sorted(p.name for p in d.iterdir() if p.is_dir())
        assert sorted(order) == sorted(members), d
    for ex in (ROOT / "Examples").glob("*.mo"):
        if ex.name != "package.mo":
            assert re.search(r"experiment\(StartTime = 0, StopTime = [\d.e-]+, Interval", ex.read_text()), ex


# ----------------------------------------------------------------------------------------------
# Modelica vs Python
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def car_example(stub):
    return FlatODE(flatten("CurvedRailCosim.Examples.CarOnRigidRailSinusoidalRoughness", stub))


def test_flattened_car_is_balanced_with_ten_body_states(car_example):
    ode = car_example
    assert ode.n_equations == ode.n_unknowns
    assert len(ode.state_names) == 20 and all(n.endswith((".z", ".theta", ".w", ".omega")) for n in ode.state_names)
    assert sorted(ode.dummy_names) == sorted(f"car.{s}.s_rel" for s in
                                             ("secondary1", "secondary2", "primary1", "primary2", "primary3", "primary4"))


def test_static_equilibrium_equals_python(car_example):
    # rigid rail; roughness of the example at t = 0 (A sin(2 pi s_i / 0.2) at s_i = 0, -2.2, -12.6, -14.8 m)
    ode = car_example
    x0 = ode.initial_state()
    model = VehicleModel(TrainParams(cars=(metro_car("T"),)))
    r0 = sinus_roughness(model, 30e-6, 0.2)(0.0)
    q, F = model.static_equilibrium(0.0, r0)
    names = ["car.carbody.z", "car.carbody.theta", "car.bogie1.z", "car.bogie1.theta", "car.bogie2.z",
             "car.bogie2.theta"] + [f"car.wheelset{i}.z" for i in range(1, 5)]
    z_mod = np.array([x0[ode.state_names.index(n)] for n in names])
    assert np.all(np.abs(z_mod - q) <= 1e-9 * np.abs(q).max())
    F_mod = np.array(ode.output_function([f"car.contact{i}.F" for i in range(1, 5)])(x0, 0.0)).ravel()
    assert np.all(np.abs(F_mod - F) <= 1e-9 * F.max())
    # the metro preset: 140 kN axle load, 70 kN per wheel on one rail
    assert np.all(np.abs(F_mod - 70e3) <= 1e-9 * 70e3)


def _compare(F_mod, F_py):
    rng = F_py.max() - F_py.min()
    err = np.abs(F_mod - F_py).max() / rng
    return err, rng


def test_car_on_rigid_rail_sinusoidal_roughness_equals_python(car_example):
    t = np.arange(0.0, T_END + DT_OUT / 2, DT_OUT)
    x0, F_mod = car_example.simulate(t, [f"car.contact{i}.F" for i in range(1, 5)])
    model = VehicleModel(TrainParams(cars=(metro_car("T"),)))
    _, _, F_py = python_forces(1, lambda t: np.zeros(4), sinus_roughness(model, 30e-6, 0.2), t)
    err, rng = _compare(F_mod, F_py)
    print(f"car, rigid rail, 30 um at 0.2 m (69 Hz): force range {rng / 1e3:.1f} kN, max difference "
          f"{err:.2e} of the range")
    assert rng > 20e3            # a real dynamic test: the force swings by tens of kN
    assert err < TOL_DYN


def test_contact_loss_equals_python(stub):
    # 50 um at 0.1 m (139 Hz): the wheels briefly lose contact (F = 0) near the force minima
    ode = FlatODE(flatten("CurvedRailCosim.Examples.CarOnRigidRailSinusoidalRoughness", stub,
                          {"amplitude": 50e-6, "wavelength": 0.1}))
    t = np.arange(0.0, 0.1 + DT_OUT / 2, DT_OUT)
    _, F_mod = ode.simulate(t, [f"car.contact{i}.F" for i in range(1, 5)])
    model = VehicleModel(TrainParams(cars=(metro_car("T"),)))
    _, _, F_py = python_forces(1, lambda t: np.zeros(4), sinus_roughness(model, 50e-6, 0.1), t)
    err, rng = _compare(F_mod, F_py)
    print(f"car, contact loss: {np.mean(F_py == 0):.0%} of samples without contact, max difference {err:.2e} of the range")
    assert (F_py == 0.0).any() and (F_mod == 0.0).any()
    assert err < TOL_DYN


def test_train_on_prescribed_rail_equals_python(stub):
    # the example: 2 cars, rail under wheel i = 1 mm + 20 um sin(2 pi 150 Hz (t - (i-1) 1 ms)),
    # roughness 10 um at 0.25 m; checks the wheel numbering and offsets of the second car too
    ode = FlatODE(flatten("CurvedRailCosim.Examples.MetroTrainPrescribedRail", stub))
    n = 8
    t = np.arange(0.0, 0.1 + DT_OUT / 2, DT_OUT)
    x0, F_mod = ode.simulate(t, [f"train.F[{i}]" for i in range(1, n + 1)])
    model = VehicleModel(TrainParams(cars=(metro_car("T"),) * 2))
    lag = np.arange(n) * 1e-3

    def u(t):
        return 1e-3 + 20e-6 * np.sin(2 * np.pi * 150 * (t - lag))
    _, _, F_py = python_forces(2, u, sinus_roughness(model, 10e-6, 0.25), t)
    err, rng = _compare(F_mod, F_py)
    print(f"2-car train, prescribed rail: force range {rng / 1e3:.1f} kN, max difference {err:.2e} of the range")
    assert rng > 5e3
    assert err < TOL_DYN


def test_train_has_the_interface_of_the_vehicle_fmu(stub):
    # the 6-car Train: inputs u_rail[24], v_rail[24], outputs F[24] (and z_wheel[24]), the names of
    # the vehicle FMU's coupling variables (reference: the FMU builder's variable list)
    from railcosim.fmus.build import vehicle_units

    m = flatten("CurvedRailCosim.Vehicles.Train", stub)
    inputs = {v.symbol.name(): v.symbol.shape for v in m.inputs}
    assert inputs == {"u_rail": (24, 1), "v_rail": (24, 1)}
    assert set(m.outputs) == {"F", "z_wheel"}
    shapes = {v.symbol.name(): v.symbol.shape for v in m.alg_states}
    assert shapes["F"] == shapes["z_wheel"] == (24, 1)
    fmu_vars = set(vehicle_units(6))
    for name in ("u_rail", "v_rail", "F", "z_wheel"):
        assert {f"{name}[{i}]" for i in range(1, 25)} <= fmu_vars
