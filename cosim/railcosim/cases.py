"""Case files (TOML): loading and conversion into validated core parameter objects.

A case is a shipped name (``metro_r400``, ``yang2001``: ``railcosim/case_files/*.toml``) or a path to a
TOML file. README.md and docs/cli.md document the format; the shipped files are commented examples.
"""
from __future__ import annotations

import contextlib
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from curvedrail import params as P
from curvedrail import _validate as v
from curvedrail._validate import ParameterError
from curvedrail.track.finite import FiniteBeam


def shipped_cases() -> list[str]:
    """Names of the case files shipped with the package."""
    return sorted(p.name[:-5] for p in (resources.files("railcosim") / "case_files").iterdir() if p.name.endswith(".toml"))


# ----------------------------------------------------------------------------------------------
# What a case file may hold: every table, every key, its type. Ranges are not written here:
# they are checked by the objects the values go to (curvedrail.params, curvedrail.vehicle,
# curvedrail.models.train_model, curvedrail.models.track_model), whose messages name the value by ``core``;
# :func:`case_names` renames those to the case-file key. Adding a key is one line.
# ----------------------------------------------------------------------------------------------
NUMBER, INTEGER, STRING, BOOL, TABLE, NUMBERS = "number", "integer", "string", "boolean", "table", "list of numbers"


@dataclass(frozen=True)
class Key:
    """A key of a case-file table: its name, allowed type(s), the allowed strings (a tuple, or a
    callable returning one), whether inf is a valid number, the name the core uses for it in
    its messages, and whether its table is walked (False: checked by its own parser)."""

    name: str
    kinds: tuple | str
    choices: tuple | object = ()
    core: tuple | str = ()
    inf_ok: bool = False
    walk: bool = True
    limits: tuple = (None, None)


#: What the ``limits`` of CASE_KEYS are: the range in which the models are known to compute
#: soundly (receptances finite, matrices not singular; probed decade by decade on the shipped
#: cases), wider than any rail, pad, sleeper or girder, where the core's own rule is open-ended
#: (E_Pa > 0, say). Checked after the core's rules (check_limits).
SOUND = "the range the track models are checked for"



#: [coupling] form: the two coupling forms (railcosim.fmus.build builds each)
FORMS = ("force", "contact")
#: [roughness] type and the vehicle FMU's roughness.type code
ROUGHNESS_TYPES = {"none": 0, "iso3095": 1, "cnossos": 2, "fra": 3, "file": 4}

#: Vehicle-side variable names (templates in the wheel number i) that the rail's F[i], u[i], v[i],
#: u_free[i] and C[i] connect to; a case's [coupling.mapping] table overrides them, so that a
#: vehicle FMU from another tool (Simpack, a Modelica export, ...) can replace ours.
DEFAULT_MAPPING = {"force": "F_mean[{i}]", "rail_displacement": "u_rail[{i}]", "rail_velocity": "v_rail[{i}]",
                   "interface_displacement": "u_rail_free[{i}]", "interface_compliance": "C_rail[{i}]"}

#: How far (m) before and after the observation point the pass-by is simulated by default.
MARGIN_M = 10.0


def _roughness_types():
    return tuple(ROUGHNESS_TYPES)


def _roll_keys():
    from curvedrail.models.two_rail_train import ROLL_CASE_KEYS
    return tuple(ROLL_CASE_KEYS)


def _algorithms():
    from .coupling.pipelined import ALGORITHMS

    return ALGORITHMS


def _forms():
    return tuple(FORMS)


def _mapping_keys():
    return tuple(Key(k, STRING) for k in DEFAULT_MAPPING)


def _end_conditions():
    from curvedrail.track.finite import END_CONDITIONS

    return tuple(END_CONDITIONS)


def _element(label: str) -> tuple:
    return (Key("model", STRING, lambda: tuple(sorted(P.PAD_MODELS))),
            Key("k_N_per_m", NUMBER, core=f"{label}.k", limits=(None, 1e12)),
            Key("c_Ns_per_m", NUMBER, core=f"{label}.c", limits=(None, 1e8)),
            Key("eta_max", NUMBER, core=f"{label}.eta_max"),
            Key("f_peak_Hz", NUMBER, core=f"{label}.f_peak", limits=(1e-3, 1e5)),
            Key("eta", NUMBER, core=f"{label}.eta"))


#: table ("" the top level, dotted below it) -> its keys; a callable gives them when needed
CASE_KEYS: dict = {
    "": (Key("name", STRING), Key("description", STRING), Key("track", TABLE), Key("receptance", TABLE),
         Key("train", TABLE), Key("roughness", TABLE), Key("observation", TABLE), Key("simulation", TABLE),
         Key("coupling", TABLE), Key("moving_load", TABLE), Key("sweep", TABLE, walk=False), Key("fmu", TABLE)),
    "track": (Key("kind", STRING, ("periodic", "finite")), Key("rail", (STRING, TABLE), core="track.rail"),
              Key("spacing_m", NUMBER, core="track.spacing", limits=(0.05, 100.0)),
              Key("radius_m", (NUMBER, STRING), ("inf", "straight"), core="track.radius_m", inf_ok=True),
              Key("rail_loss_factor", NUMBER, core="rail.loss_factor"),
              Key("rail_loss_frequency_Hz", NUMBER, core="rail.loss_frequency", limits=(1.0, 1e5)),
              Key("support", TABLE), Key("length_m", NUMBER, core="beam.length_m", limits=(None, 1e4)),
              Key("left", STRING, _end_conditions, core="beam.left"),
              Key("right", STRING, _end_conditions, core="beam.right"),
              Key("cant_m", NUMBER, limits=(-0.3, 0.3)), Key("rail_distance_m", NUMBER, limits=(0.5, 2.5)),
              Key("rails", INTEGER)),                      # 1 or 2: railcosim.jobs.two_rails
    "track.rail": (Key("name", STRING), Key("E_Pa", NUMBER, core="rail.E", limits=(1e8, 1e13)), Key("nu", NUMBER, core="rail.nu"),
                   Key("rho_kg_per_m3", NUMBER, core="rail.rho", limits=(10.0, 1e5)),
                   Key("A_m2", NUMBER, core="rail.A", limits=(1e-5, 50.0)),
                   Key("I_m4", NUMBER, core="rail.I", limits=(1e-9, 1e3)),
                   Key("I_lat_m4", NUMBER, core="rail.I_lat", limits=(1e-9, 1e3)),
                   Key("J_m4", NUMBER, core="rail.J", limits=(1e-10, 1e3)),
                   Key("I_w_m6", NUMBER, core="rail.I_w", limits=(None, 1e3)),
                   Key("shear_coef", NUMBER, core="rail.shear_coef", limits=(0.1, None)),
                   Key("e_sc_m", NUMBER, core="rail.e_sc", limits=(-1.0, 1.0)),
                   Key("I_p_m4", NUMBER, core="rail.I_p", limits=(1e-9, 1e3)), Key("warping_inertia", BOOL),
                   Key("lateral_shear_coef", NUMBER, core="rail.lateral_shear_coef"),
                   Key("head_height_m", NUMBER, core="rail.head_height"),
                   Key("foot_height_m", NUMBER, core="rail.foot_height")),
    "track.support": (Key("type", STRING, ("direct_fixation", "double_layer")),
                      Key("pad_width_m", NUMBER, core="pad.width", limits=(None, 1.0)),
                      Key("sleeper_mass_kg", NUMBER, core="sleeper.mass", limits=(None, 1e5)),
                      Key("pad", TABLE), Key("ballast", TABLE),
                      Key("lateral_k_N_per_m", NUMBER, core="lateral.k"),
                      Key("lateral_c_Ns_per_m", NUMBER, core="lateral.c"),
                      Key("longitudinal_k_N_per_m", NUMBER, core="longitudinal.k"),
                      Key("longitudinal_c_Ns_per_m", NUMBER, core="longitudinal.c"),
                      Key("lateral_ballast_k_N_per_m", NUMBER, core="lateral_ballast.k"),
                      Key("lateral_ballast_c_Ns_per_m", NUMBER, core="lateral_ballast.c")),
    "track.support.pad": _element("pad"),
    "track.support.ballast": _element("ballast"),
    "receptance": (Key("f_min_Hz", NUMBER), Key("f_max_Hz", NUMBER), Key("n_frequencies", INTEGER),
                   Key("spacing", STRING, ("log", "linear")),
                   Key("load_position", (NUMBER, STRING), ("support", "midspan")), Key("response_offsets_m", NUMBERS)),
    "train": (Key("cars", STRING), Key("axle_load_N", NUMBER, core="axle_load_N", limits=(None, 1e6)),
              Key("speed_m_per_s", NUMBER, core=("speed", "speed_m_per_s"), limits=(None, 150.0)),
              Key("front_position_m", NUMBER, core="s_front"),
              Key("contact_offset_m", NUMBER, core="wheel.e[1]"), Key("roll", TABLE)),
    "train.roll": lambda: tuple(Key(k, NUMBER) for k in _roll_keys()),   # curvedrail.models.two_rail_train.ROLL_CASE_KEYS
    "roughness": (Key("type", STRING, _roughness_types), Key("seed", INTEGER, core="roughness.seed"),
                  Key("scale", NUMBER, core="roughness.scale", limits=(None, 100.0)), Key("length_m", NUMBER, core="roughness.length"),
                  Key("dx_m", NUMBER, core="roughness.dx"), Key("fra_class", INTEGER, core="roughness.fra_class"),
                  Key("file", STRING, core="roughness.file"),
                  Key("rails", STRING, ("same", "independent"))),     # two rails: railcosim.jobs.two_rails
    "observation": (Key("position_m", NUMBER, core="obs.s"),
                    Key("contact_patch_m", NUMBER, core="obs.contact_patch")),
    "simulation": (Key("dt_s", NUMBER), Key("substeps", INTEGER, core="simulation.substeps"),
                   Key("duration_s", NUMBER), Key("algorithm", STRING, _algorithms), Key("tol", NUMBER),
                   Key("interface", BOOL), Key("record_every", INTEGER)),
    "coupling": (Key("vehicle_fmu", STRING), Key("mapping", TABLE), Key("form", STRING, _forms),
                 Key("step_s", NUMBER)),
    "coupling.mapping": _mapping_keys,
    "fmu": (Key("master_variables", BOOL),          # build-fmus: railcosim.fmus.build.master_variables_of
            Key("lateral", BOOL)),                  # the rail FMU in both planes: railcosim.fmus.build.lateral_of
    "moving_load": (Key("speed_m_per_s", NUMBER, core="speed_m_per_s"), Key("load_N", NUMBER, core="load_N"),
                    Key("receiver_m", NUMBER, core="receiver_m"), Key("load_frequency_Hz", NUMBER, core="load_frequency_Hz"),
                    Key("t_end_s", NUMBER, core="t_end_s"), Key("window_factor", NUMBER, core="window_factor"),
                    Key("alias_tol", NUMBER, core="alias_tol"), Key("rtol", NUMBER, core="rtol"),
                    Key("f_max_Hz", NUMBER, core="f_max_Hz"), Key("f_cap_Hz", NUMBER, core="f_cap_Hz"),
                    Key("ds_m", NUMBER, core="ds_m")),
}


def label(table: str, key: str) -> str:
    """How a case-file key is named in messages: ``[train] speed_m_per_s`` (``name`` at the top)."""
    return f"[{table}] {key}" if table else key


def _keys(table: str) -> dict:
    keys = CASE_KEYS.get(table, ())
    return {k.name: k for k in (keys() if callable(keys) else keys)}


def _type_ok(value, kind: str, inf_ok: bool) -> bool:
    if kind == NUMBER:
        return (isinstance(value, (int, float)) and not isinstance(value, bool)
                and (math.isfinite(value) or (inf_ok and math.isinf(value))))
    if kind == INTEGER:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == STRING:
        return isinstance(value, str)
    if kind == BOOL:
        return isinstance(value, bool)
    if kind == TABLE:
        return isinstance(value, dict)
    if kind == NUMBERS:
        return isinstance(value, list) and all(_type_ok(x, NUMBER, False) for x in value)
    raise AssertionError(kind)


def check_keys(case: dict, table: str = "") -> None:
    """Every key of the case (or of one of its tables) known, of an allowed type, strings among
    the allowed ones; tables walked recursively. ParameterError naming the first offence."""
    known = _keys(table)
    for name, value in case.items():
        key = known.get(name)
        if key is None:
            raise ParameterError(f"{label(table, name)} = {_short(value)} is invalid: not a key of "
                                 f"{'the case file' if not table else f'[{table}]'} (known: {', '.join(known)})")
        kinds = (key.kinds,) if isinstance(key.kinds, str) else key.kinds
        choices = key.choices() if callable(key.choices) else key.choices
        if not any(_type_ok(value, k, key.inf_ok) for k in kinds):
            rule = _spec_rule(key)
            want = " or ".join(("a finite number" if k == NUMBER and not key.inf_ok else
                                "a number" if k == NUMBER else
                                f"one of {list(choices)}" if k == STRING and choices else
                                "a list of finite numbers" if k == NUMBERS else
                                f"a {k}" if k != INTEGER else "an integer") for k in kinds)
            raise ParameterError(f"{label(table, name)} = {_short(value)} is invalid: must be {want}{rule}")
        if isinstance(value, str) and choices and value not in choices:
            alt = [k for k in kinds if k != STRING]
            raise ParameterError(f"{label(table, name)} = {value!r} is invalid: must be one of {list(choices)}"
                                 + (f" or a {' or '.join(alt)}" if alt else ""))
        if isinstance(value, dict) and key.walk:
            check_keys(value, f"{table}.{name}" if table else name)


def _spec_rule(key: Key) -> str:
    """' > 0 (m/s)': the range and unit of the vehicle FMU's ParamSpec the key goes to, if any."""
    from curvedrail.models.train_model import _SPECS

    for core in ((key.core,) if isinstance(key.core, str) else key.core):
        spec = _SPECS.get(core)
        if spec is not None:
            rule = {"pos": " > 0", "nonneg": " >= 0"}.get(spec.check[0], "")
            if spec.check[0] == "range":
                rule = f" in [{spec.check[1]:g}, {spec.check[2]:g}]"
            if spec.check[0] == "choice":
                rule = f" in {spec.check[1]}..{spec.check[2]}"
            return rule + (f" ({spec.unit})" if spec.unit not in ("", "1") else "")
    return ""


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_limits(case: dict, tables) -> None:
    """The ``limits`` of CASE_KEYS for the keys present in ``tables`` (top-level names), after
    the core's own rules have passed: the range the models are checked for (SOUND)."""
    def walk(t: dict, table: str):
        known = _keys(table)
        for name, value in t.items():
            key = known.get(name)
            if key is None:
                continue
            if isinstance(value, dict):
                walk(value, f"{table}.{name}")
            elif isinstance(value, (int, float)) and not isinstance(value, bool) and key.limits != (None, None):
                lo, hi = key.limits
                if (lo is not None and not value >= lo) or (hi is not None and not value <= hi):
                    rule = (f"in [{lo:g}, {hi:g}]" if lo is not None and hi is not None else
                            f">= {lo:g}" if lo is not None else f"<= {hi:g}")
                    raise ParameterError(f"{label(table, name)} = {value!r} is invalid: must be {rule} ({SOUND})")
    for name in tables:
        if isinstance(case.get(name), dict):
            walk(case[name], name)


#: core name -> case-file label, from the ``core`` fields of CASE_KEYS
def core_names(tables=None) -> dict[str, str]:
    out = {}
    for table, keys in CASE_KEYS.items():
        if tables is not None and table.split(".")[0] not in tables:
            continue
        for k in (keys() if callable(keys) else keys):
            for core in ((k.core,) if isinstance(k.core, str) else k.core):
                out[core] = label(table, k.name)
    return out


@contextlib.contextmanager
def case_names(*tables, extra: dict | None = None):
    """Re-raise a core ParameterError under the case-file name of the value it names (the core
    names it by its FMI name, e.g. ``rail.E`` -> ``[track.rail] E_Pa``), looking the
    names up among the keys of ``tables`` (top-level table names; all if none) and ``extra``."""
    try:
        yield
    except ParameterError as exc:
        raise ParameterError(rename(str(exc), tables or None, extra)) from None


def rename(msg: str, tables=None, extra: dict | None = None) -> str:
    names = {**core_names(tables), **(extra or {})}
    head = msg.split(" ", 1)
    if head and head[0] in names:
        return names[head[0]] + (" " + head[1] if len(head) > 1 else "")
    return msg


#: Keys of a case that name files: a relative path is resolved against the case file's folder.
FILE_KEYS = (("roughness", "file"), ("coupling", "vehicle_fmu"))


def load_case(case: str | Path) -> dict:
    """Read a case by shipped name or path; returns the parsed TOML as a dict. The paths of
    :data:`FILE_KEYS` that are relative are resolved against the case file's folder (a shipped
    case's: the package's case_files folder)."""
    path = Path(case)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ParameterError(f"case = {str(case)!r} is invalid: no such file")
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"case = {str(case)!r} is invalid: cannot be read ({exc})") from None
        folder = path.resolve().parent
    else:
        res = resources.files("railcosim") / "case_files" / f"{case}.toml"
        if not res.is_file():
            raise ParameterError(f"case = {case!r} is invalid: must be a TOML file or one of {shipped_cases()}")
        text = res.read_text()
        folder = Path(str(res)).parent
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"case = {str(case)!r} is invalid: TOML error: {exc}") from None
    data.setdefault("name", path.stem)
    for table, key in FILE_KEYS:
        t = data.get(table)
        if isinstance(t, dict) and isinstance(t.get(key), str) and t[key] and not Path(t[key]).is_absolute():
            t[key] = str(folder / t[key])
    return data


def _get(table: dict, key: str, where: str):
    if key not in table:
        raise ParameterError(f"{label('' if where == 'case' else where, key)} is missing from the case file")
    return table[key]


def rail_from(spec, where="track.rail") -> P.RailSection:
    """A rail preset name ('CHN60') or a table with E_Pa, nu, rho_kg_per_m3, A_m2, I_m4, ..."""
    if isinstance(spec, str):
        presets = {"CHN60": P.CHN60}
        if spec not in presets:
            raise ParameterError(f"[track] rail = {spec!r} is invalid: must be one of {sorted(presets)} or a table")
        return presets[spec]
    g = lambda k: _get(spec, k, where)  # noqa: E731
    return P.RailSection(
        name=spec.get("name", "custom"), E=g("E_Pa"), nu=g("nu"), rho=g("rho_kg_per_m3"), A=g("A_m2"),
        I=g("I_m4"), I_lat=g("I_lat_m4"), J=g("J_m4"), I_w=spec.get("I_w_m6", 0.0),
        shear_coef=g("shear_coef"), e_sc=spec.get("e_sc_m", 0.0), I_p=spec.get("I_p_m4"),
        warping_inertia=spec.get("warping_inertia", True),
    )


def element_from(spec: dict, where: str, name: str = "pad"):
    """A resilient element: {model = kelvin|zener|hysteretic, k_N_per_m, ...}."""
    model = spec.get("model", "kelvin")
    k = _get(spec, "k_N_per_m", where)
    if model == "kelvin":
        return P.Kelvin(k, spec.get("c_Ns_per_m", 0.0), name)
    if model == "zener":
        return P.Zener(k, _get(spec, "eta_max", where), _get(spec, "f_peak_Hz", where), name)
    if model == "hysteretic":
        return P.Hysteretic(k, _get(spec, "eta", where), name)
    raise ParameterError(f"{label(where, 'model')} = {model!r} is invalid: must be one of {sorted(P.PAD_MODELS)}")


def support_from(spec: dict, where="track.support"):
    kind = spec.get("type", "direct_fixation")
    width = spec.get("pad_width_m", 0.15)
    pad = element_from(_get(spec, "pad", where), where + ".pad")
    if kind == "direct_fixation":
        return P.DirectFixation(pad, width)
    if kind == "double_layer":
        return P.DoubleLayer(pad, _get(spec, "sleeper_mass_kg", where),
                             element_from(_get(spec, "ballast", where), where + ".ballast", "ballast"), width)
    raise ParameterError(f"{label(where, 'type')} = {kind!r} is invalid: must be 'direct_fixation' or 'double_layer'")


def _radius(t: dict) -> float:
    r = t.get("radius_m", math.inf)
    r = math.inf if (isinstance(r, str) and r.lower() in ("inf", "straight")) else float(r)
    if r == 0.0:
        raise ParameterError("[track] radius_m = 0.0 is invalid: must be nonzero, or inf for a straight track")
    return r


def _damped(rail: P.RailSection, t: dict) -> P.RailSection:
    """The rail with the track table's rail_loss_factor (at rail_loss_frequency_Hz), if given."""
    from dataclasses import replace

    if "rail_loss_factor" not in t:
        return rail
    return replace(rail, loss_factor=t["rail_loss_factor"], loss_frequency=t.get("rail_loss_frequency_Hz", 1000.0))


def track_from(case: dict) -> P.Track:
    """The periodic track of a case (track.kind = 'periodic')."""
    t = _get(case, "track", "case")
    return P.Track(_damped(rail_from(t.get("rail", "CHN60")), t), support_from(_get(t, "support", "track")),
                   spacing=_get(t, "spacing_m", "track"), radius=_radius(t))


def track3d_from(case: dict):
    """The periodic track of a case with both planes (docs/physics-lateral.md): the section
    heights from [track.rail] (defaults CHN60; the centroid from e_sc_m), the fasteners' lateral
    and longitudinal Kelvin elements from [track.support] (defaults: the metro values for
    direct fixation, the ballasted preset's for a double layer)."""
    from curvedrail.track import lateral as L

    t = _get(case, "track", "case")
    track = track_from(case)
    sec = _section3d(t, track.rail)
    s = t.get("support", {})
    d = L.BALLASTED_LATERAL if isinstance(track.support, P.DoubleLayer) else L.METRO_LATERAL
    el = lambda key, e: P.Kelvin(s.get(f"{key}_k_N_per_m", e.k), s.get(f"{key}_c_Ns_per_m", e.c), key)  # noqa: E731
    ballast = el("lateral_ballast", d.ballast) if isinstance(track.support, P.DoubleLayer) else None
    return L.Track3D(track, sec, L.LateralSupport(el("lateral", d.lateral), el("longitudinal", d.longitudinal), ballast))


def _section3d(t: dict, rail):
    """The rail's section heights of [track.rail] (defaults CHN60's; the centroid from e_sc_m)."""
    from curvedrail.track import lateral as L

    r = t.get("rail", "CHN60")
    r = r if isinstance(r, dict) else {}
    return L.LateralSection(r.get("lateral_shear_coef", 0.5), r.get("head_height_m", 0.134),
                            r.get("foot_height_m", -0.042), rail.e_sc)


def beam3d_from(case: dict, f_max_Hz: float = 5000.0):
    """The finite beam of a case in both planes (curvedrail.track.finite3d.FiniteTrack3D): the rail
    and its section heights, with [track.support] its fasteners (every spacing_m from 0, as
    :func:`beam_from`, their lateral and longitudinal elements as :func:`track3d_from`); ends
    'fork' (w, v, φ held), 'clamped' or 'free'."""
    from curvedrail.track import lateral as L
    from curvedrail.track.finite3d import FiniteTrack3D

    beam = beam_from(case, f_max_Hz)                # the checks of the out-of-plane beam
    t = _get(case, "track", "case")
    if "support" in t:
        t3 = track3d_from(case)
        positions = beam.support_positions
    else:                                          # no fasteners: the track's support is not used
        track = P.Track(beam.rail, P.DirectFixation(P.Kelvin(1.0, 0.0)), spacing=min(beam.length, 1.0),
                        radius=_radius(t))
        t3, positions = L.Track3D(track, _section3d(t, beam.rail)), []
    return FiniteTrack3D(t3, beam.length, beam.left, beam.right, positions, f_max_Hz)


#: Most supports of a finite beam (length_m / spacing_m), and of its elements' count: beyond
#: that the beam's matrices take more memory than a workstation has.
MAX_BEAM_SUPPORTS = 100_000


def beam_from(case: dict, f_max_Hz: float = 5000.0) -> FiniteBeam:
    """The finite beam of a case (track.kind = 'finite'), with optional periodic supports."""
    t = _get(case, "track", "case")
    radius = _radius(t)
    kappa = 0.0 if math.isinf(radius) else 1.0 / radius
    support, positions = None, ()
    if "support" in t:
        support = support_from(t["support"])
        d = P.Track(P.CHN60, support, _get(t, "spacing_m", "track")).spacing        # checked as for a track
        L = _get(t, "length_m", "track")
        if L / d > MAX_BEAM_SUPPORTS:
            raise ParameterError(f"[track] length_m = {L!r} is invalid: must be <= {MAX_BEAM_SUPPORTS} "
                                 f"supports of spacing_m = {d:g} m")
        positions = np.arange(0.0, L + 1e-9, d)
    return FiniteBeam(_damped(rail_from(_get(t, "rail", "track")), t), _get(t, "length_m", "track"), kappa,
                      t.get("left", "fork"), t.get("right", "fork"), support, positions, f_max_Hz)


def track_kind(case: dict) -> str:
    kind = case.get("track", {}).get("kind", "periodic")
    if kind not in ("periodic", "finite"):
        raise ParameterError(f"[track] kind = {kind!r} is invalid: must be 'periodic' or 'finite'")
    return kind


@dataclass(frozen=True)
class ReceptanceSettings:
    """Frequencies (Hz), load position (m) and response positions (m) of a receptance study."""

    frequency_Hz: np.ndarray
    load_position_m: float
    response_positions_m: np.ndarray


#: Limits of a receptance study: the beam models hold to a few kHz, and a finite beam's element
#: count grows with the highest frequency; more frequencies or offsets only cost time and memory.
MAX_FREQUENCY_HZ = 20_000.0
MAX_FREQUENCIES = 100_000
MAX_OFFSETS = 1000


def receptance_settings(case: dict, f_min=None, f_max=None, n=None, load_position=None,
                        response_offsets=None, spacing=None) -> ReceptanceSettings:
    """Settings from the case's [receptance] table, overridden by explicit arguments (named in
    messages by their command-line flags)."""
    r = dict(case.get("receptance", {}))

    def pick(flag, value, key, default):
        if value is not None:
            return flag, value
        return label("receptance", key), r.get(key, default)

    name_lo, f_min = pick("--f-min", f_min, "f_min_Hz", 1.0)
    name_hi, f_max = pick("--f-max", f_max, "f_max_Hz", 5000.0)
    name_n, n = pick("--n", n, "n_frequencies", 400)
    spacing = spacing or r.get("spacing", "log")
    f_min = v.in_range(name_lo, f_min, 0.0, MAX_FREQUENCY_HZ, lo_open=True)
    f_max = v.in_range(name_hi, f_max, 0.0, MAX_FREQUENCY_HZ, lo_open=True)
    if not f_max > f_min:
        raise ParameterError(f"{name_hi} = {f_max!r} is invalid: must be > {name_lo} = {f_min:g}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 2 <= n <= MAX_FREQUENCIES:
        raise ParameterError(f"{name_n} = {n!r} is invalid: must be an integer in [2, {MAX_FREQUENCIES}]")
    if spacing not in ("log", "linear"):
        raise ParameterError(f"[receptance] spacing = {spacing!r} is invalid: must be 'log' or 'linear'")
    f = np.geomspace(f_min, f_max, n) if spacing == "log" else np.linspace(f_min, f_max, n)
    name_pos, pos = pick("--load-position", load_position, "load_position", "support")
    kind = track_kind(case)
    if kind == "periodic":
        d = _get(case["track"], "spacing_m", "track")
        named = {"support": 0.0, "midspan": 0.5 * d}
    else:
        L = _get(case["track"], "length_m", "track")
        named = {"midspan": 0.5 * L, "support": 0.0}
    if isinstance(pos, str) and pos in named:
        xi = named[pos]
    else:
        try:
            xi = v.finite(name_pos, pos)
        except ParameterError:
            raise ParameterError(f"{name_pos} = {pos!r} is invalid: must be 'support', 'midspan' or a finite "
                                 f"distance in m") from None
    name_off, offs = pick("--response-offsets", response_offsets, "response_offsets_m", [0.0])
    offs = list(offs) if isinstance(offs, (list, tuple, np.ndarray)) else [offs]
    if not 1 <= len(offs) <= MAX_OFFSETS:
        raise ParameterError(f"{name_off} = {_short(offs)} is invalid: must hold 1 to {MAX_OFFSETS} offsets in m")
    x = xi + v.finite_array(name_off, [v.finite(name_off, o) for o in offs])
    if kind == "finite":      # positions on the beam
        v.in_range(name_pos, xi, 0.0, L)
        for xj, o in zip(x, offs):
            if not 0.0 <= xj <= L:
                raise ParameterError(f"{name_off} = {o!r} is invalid here: the response position "
                                     f"{name_pos} + offset = {xj:g} m must be in [0, {L:g}] (the beam)")
    return ReceptanceSettings(f, xi, x)


#: Most cars of a train (4 wheels each): the rail's Green's functions grow with the square of the
#: number of wheels.
MAX_CARS = 20


def train_from(case: dict):
    """The train of a case's [train] table (the metro preset: car kinds and axle load)."""
    from curvedrail.vehicle import metro_train

    tr = case.get("train", {})
    cars = tr.get("cars", "TMTMMT")
    if not (isinstance(cars, str) and 1 <= len(cars) <= MAX_CARS and set(cars) <= set("TM")):
        raise ParameterError(f"[train] cars = {_short(cars)} is invalid: must be 1 to {MAX_CARS} car kinds from the "
                             f"front, T (trailer) or M (motor), e.g. 'TMTMMT'")
    with case_names("train"):
        return metro_train(cars, float(tr.get("axle_load_N", 140e3)))


def front_position(case: dict) -> float:
    """Arc length (m) of the front wheel at t = 0."""
    return float(case.get("train", {}).get("front_position_m", -12.0))


# ----------------------------------------------------------------------------------------------
# Checking a whole case before a job starts
# ----------------------------------------------------------------------------------------------
JOBS = ("receptance", "moving-load", "build-fmus", "simulate", "sweep")


def check_track(case: dict):
    """The case's track (periodic) or beam (finite), built as the jobs build it: the ranges are
    those of curvedrail.params and curvedrail.track.finite, named by the case-file keys."""
    if "track" not in case:
        raise ParameterError("[track] is missing from the case file: every case describes a track")
    with case_names("track"):
        if track_kind(case) == "periodic":
            from curvedrail.track.periodic import PeriodicTrack

            track = track_from(case)
            check_limits(case, ("track",))
            PeriodicTrack(track, [1.0])          # the model's own checks (warping length against the spacing)
            return track
        beam = beam_from(case)
    check_limits(case, ("track",))
    check_beam_elements(beam)
    return beam


#: Most elements of a finite beam's mesh (its length over the element length the section's
#: wavelengths at the highest frequency allow): the job's memory grows with it.
MAX_BEAM_ELEMENTS = 20_000


def check_beam_elements(beam: FiniteBeam) -> None:
    n = beam.length / beam.h_max
    if n > MAX_BEAM_ELEMENTS:
        raise ParameterError(f"[track] length_m = {beam.length!r} is invalid for this beam up to {beam.f_max_Hz:g} Hz: "
                             f"its mesh needs {n:.3g} elements of {beam.h_max:.3g} m, must be <= {MAX_BEAM_ELEMENTS} "
                             f"(a shorter beam, a stiffer or lighter section, or a lower highest frequency)")


def check_track3d(case: dict, f_max_Hz: float = 5000.0):
    """The case's track with both planes (lateral receptances), keys named as in the case file:
    a periodic track3d_from, or a finite beam3d_from (its mesh checked up to f_max_Hz)."""
    with case_names("track"):
        if track_kind(case) != "periodic":
            beam = beam3d_from(case, f_max_Hz)
            n = beam.length / beam.h_max
            if n > MAX_BEAM_ELEMENTS:
                raise ParameterError(f"[track] length_m = {beam.length!r} is invalid in both planes up to "
                                     f"{f_max_Hz:g} Hz: its mesh needs {n:.3g} elements of {beam.h_max:.3g} m, "
                                     f"must be <= {MAX_BEAM_ELEMENTS}")
            return beam
        return track3d_from(case)


#: Most samples of a random roughness profile (length_m / dx_m): 10 km at 1 mm.
MAX_ROUGHNESS_SAMPLES = 1e7


def check_roughness_file(name: str) -> None:
    """A roughness CSV (position_m, roughness_m) that exists and reads (relative paths are
    already resolved against the case file's folder by load_case)."""
    from curvedrail.vehicle.roughness import RoughnessProfile

    if not name:
        raise ParameterError("[roughness] file is missing from the case file: type = 'file' needs a CSV file "
                             "with columns position_m, roughness_m")
    path = Path(name)
    if not path.is_file():
        raise ParameterError(f"[roughness] file = {name!r} is invalid: no such file (a relative path is taken "
                             f"from the case file's folder)")
    try:
        RoughnessProfile.from_csv(path, outside="zero")
    except (ParameterError, ValueError, KeyError, TypeError, OSError, UnicodeDecodeError) as exc:
        why = str(exc).replace("\n", " ")
        raise ParameterError(f"[roughness] file = {name!r} is invalid: must be a CSV with columns position_m, "
                             f"roughness_m of finite numbers, positions increasing ({why})") from None


def positive(name: str, value) -> float:
    """A finite number > 0; the message states the whole rule (also for NaN or a string)."""
    try:
        return v.positive(name, value)
    except ParameterError:
        raise ParameterError(f"{name} = {_short(value)} is invalid: must be a finite number > 0") from None


def finite(name: str, value) -> float:
    try:
        return v.finite(name, value)
    except ParameterError:
        raise ParameterError(f"{name} = {_short(value)} is invalid: must be a finite number") from None


def default_duration(case: dict) -> float:
    """Until the last wheel is MARGIN_M past the observation point (front starts where the case says)."""
    from curvedrail.vehicle import VehicleModel

    model = VehicleModel(train_from(case))
    V = float(case.get("train", {}).get("speed_m_per_s", 50 / 3.6))
    x_obs = float(case.get("observation", {}).get("position_m", 0.0))
    s_last = front_position(case) - model.wheel_offsets_m[-1]
    return (x_obs + MARGIN_M - s_last) / V
