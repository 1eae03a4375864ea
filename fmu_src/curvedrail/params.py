"""Parameter objects of the rail, its supports and the track (SI units, validated on creation).

Presets (see ``../shared/docs/physics.md`` section 3):
- :data:`CHN60`: the Chinese 60 kg/m rail (GB 2585).
- :func:`metro_direct_fixation`: the paper's metro track, fasteners 0.625 m apart directly fixed on
  a slab, k_r = 4.2 MN/m, c_r = 0.05 MN·s/m, curve radius 400 m.
- :func:`ballasted_double_layer`: a pad–sleeper–ballast track on a CHN60 rail.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from . import _validate as v


# --------------------------------------------------------------------------------------------
# Rail section
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RailSection:
    """Rail (or beam) cross-section and material, for out-of-plane dynamics about the shear centre.

    E, G in Pa; rho in kg/m³; A in m²; I (vertical bending) and I_lat (lateral) in m⁴; J St Venant
    torsion constant in m⁴; I_w warping constant in m⁶ (0: no warping, the 6-state model); shear_coef
    the vertical shear coefficient k_s; e_sc the distance of the shear centre below the centroid (m);
    I_p polar moment of inertia about the shear-centre axis in m⁴ (default I + I_lat + A e_sc²).
    Rail damping (causal, Kelvin–Voigt): E* = E (1 + iωτ), G* = G (1 + iωτ) with τ chosen so that
    the loss factor is ``loss_factor`` at ``loss_frequency`` (Hz); 0 (the default) is the paper's
    undamped rail. A point-supported undamped rail rings for ever near its pinned–pinned
    frequency, which time-domain Green's functions cannot truncate: give it a little damping there.
    """

    name: str
    E: float
    nu: float
    rho: float
    A: float
    I: float
    I_lat: float
    J: float
    I_w: float
    shear_coef: float
    e_sc: float = 0.0
    I_p: float | None = None
    warping_inertia: bool = True
    loss_factor: float = 0.0
    loss_frequency: float = 1000.0

    def __post_init__(self):
        s = object.__setattr__
        s(self, "loss_factor", v.in_range("rail.loss_factor", self.loss_factor, 0.0, 1.0))
        s(self, "loss_frequency", v.positive("rail.loss_frequency", self.loss_frequency))
        s(self, "E", v.positive("rail.E", self.E))
        s(self, "nu", v.in_range("rail.nu", self.nu, -1.0, 0.5, lo_open=True, hi_open=True))
        s(self, "rho", v.positive("rail.rho", self.rho))
        s(self, "A", v.positive("rail.A", self.A))
        s(self, "I", v.positive("rail.I", self.I))
        s(self, "I_lat", v.positive("rail.I_lat", self.I_lat))
        s(self, "J", v.positive("rail.J", self.J))
        s(self, "I_w", v.nonnegative("rail.I_w", self.I_w))
        s(self, "shear_coef", v.in_range("rail.shear_coef", self.shear_coef, 0.0, 1.0, lo_open=True))
        s(self, "e_sc", v.finite("rail.e_sc", self.e_sc))
        if self.I_p is None:
            s(self, "I_p", self.I + self.I_lat + self.A * self.e_sc**2)
        s(self, "I_p", v.positive("rail.I_p", self.I_p))

    @property
    def G(self) -> float:
        """Shear modulus E / (2 (1 + nu)) in Pa."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def damping_time(self) -> float:
        """τ = η/(2π f_ref) of the Kelvin–Voigt rail damping, s."""
        return self.loss_factor / (2.0 * math.pi * self.loss_frequency)

    @property
    def mass_per_length(self) -> float:
        """rho A in kg/m."""
        return self.rho * self.A

    @property
    def has_warping(self) -> bool:
        """True for the 8-state (Vlasov) model, False for the 6-state (St Venant) model."""
        return self.I_w > 0.0


#: CHN60 rail (GB 2585): 60.64 kg/m, A = 77.45 cm², I = 3217 cm⁴, I_lat = 524 cm⁴, E = 2.059e11 Pa.
#: J, I_w, e_sc from section analysis of a fitted profile (docs/physics.md: ±5 %, ±25 %).
CHN60 = RailSection(
    name="CHN60",
    E=2.059e11,
    nu=0.3,
    rho=60.64 / 77.45e-4,
    A=77.45e-4,
    I=3217e-8,
    I_lat=524e-8,
    J=2.3e-6,
    I_w=1.5e-8,
    shear_coef=0.4,
    e_sc=0.039,
)


# --------------------------------------------------------------------------------------------
# Resilient elements (pads, ballast): complex stiffness k*(omega)
# --------------------------------------------------------------------------------------------
def _element_name(label: str, field: str) -> str:
    """The FMU parameter an element's value is in messages: label.field ('pad.k'), or the label
    as a template ('support.lateral_{}' -> 'support.lateral_k')."""
    return label.format(field) if "{}" in label else f"{label}.{field}"


@dataclass(frozen=True)
class Kelvin:
    """Spring k (N/m) in parallel with a dashpot c (N·s/m): k* = k + i ω c. Causal."""

    k: float
    c: float = 0.0
    label: str = field(default="pad", compare=False, repr=False)
    causal = True

    def __post_init__(self):
        object.__setattr__(self, "k", v.positive(_element_name(self.label, "k"), self.k))
        object.__setattr__(self, "c", v.nonnegative(_element_name(self.label, "c"), self.c))

    def stiffness(self, omega):
        """Complex stiffness at circular frequency omega (rad/s)."""
        return self.k + 1j * np.asarray(omega, dtype=float) * self.c

    def scaled(self, factor: float) -> "Kelvin":
        return Kelvin(self.k * factor, self.c * factor, self.label)


@dataclass(frozen=True)
class Zener:
    """Standard linear solid: static stiffness k, loss factor peaking at eta_max at f_peak (Hz).

    k*(ω) = k (1 + i ω τ_ε)/(1 + i ω τ_σ) with τ_ε/τ_σ = r, ω_peak = 1/√(τ_ε τ_σ) and
    η_max = (r − 1)/(2√r). Causal; the loss factor tends to 0 at high and low frequency and never
    exceeds η_max, and the stiffness rises from k to r k.
    """

    k: float
    eta_max: float
    f_peak: float
    label: str = field(default="pad", compare=False, repr=False)
    causal = True

    def __post_init__(self):
        object.__setattr__(self, "k", v.positive(_element_name(self.label, "k"), self.k))
        object.__setattr__(self, "eta_max", v.in_range(_element_name(self.label, "eta_max"), self.eta_max, 0.0, 10.0, lo_open=True))
        object.__setattr__(self, "f_peak", v.positive(_element_name(self.label, "f_peak"), self.f_peak))

    @property
    def ratio(self) -> float:
        """r = k_inf / k_0 from eta_max = (r - 1)/(2 sqrt r)."""
        e = self.eta_max
        sr = e + math.sqrt(e * e + 1.0)
        return sr * sr

    def stiffness(self, omega):
        r = self.ratio
        w0 = 2.0 * math.pi * self.f_peak
        tau_s = 1.0 / (w0 * math.sqrt(r))
        tau_e = r * tau_s
        iw = 1j * np.asarray(omega, dtype=float)
        return self.k * (1.0 + iw * tau_e) / (1.0 + iw * tau_s)

    def scaled(self, factor: float) -> "Zener":
        return Zener(self.k * factor, self.eta_max, self.f_peak, self.label)


@dataclass(frozen=True)
class Hysteretic:
    """Constant loss factor: k* = k (1 + i η sign ω). Not causal: frequency-domain studies only."""

    k: float
    eta: float
    label: str = field(default="pad", compare=False, repr=False)
    causal = False

    def __post_init__(self):
        object.__setattr__(self, "k", v.positive(_element_name(self.label, "k"), self.k))
        object.__setattr__(self, "eta", v.in_range(_element_name(self.label, "eta"), self.eta, 0.0, 10.0))

    def stiffness(self, omega):
        w = np.asarray(omega, dtype=float)
        return self.k * (1.0 + 1j * self.eta * np.sign(w)) + 0.0 * w

    def scaled(self, factor: float) -> "Hysteretic":
        return Hysteretic(self.k * factor, self.eta, self.label)


PAD_MODELS = {"kelvin": Kelvin, "zener": Zener, "hysteretic": Hysteretic}


# --------------------------------------------------------------------------------------------
# Discrete supports
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DirectFixation:
    """Rail pad on a rigid slab (per fastener): k_v = k_pad*(ω).

    Roll restraint of the rail foot, modelled as a uniform pad of width ``pad_width`` (m) under the
    foot: k_roll = k_pad* pad_width²/12 (N·m/rad); pad_width = 0 gives no roll restraint.
    """

    pad: Kelvin | Zener | Hysteretic
    pad_width: float = 0.15

    def __post_init__(self):
        object.__setattr__(self, "pad_width", v.nonnegative("pad.width", self.pad_width))

    @property
    def causal(self) -> bool:
        return self.pad.causal

    def vertical_stiffness(self, omega):
        """Complex vertical support stiffness k_v(ω) in N/m per fastener."""
        return self.pad.stiffness(omega)

    def roll_stiffness(self, omega):
        """Complex roll stiffness about the rail axis in N·m/rad per fastener."""
        return self.pad.stiffness(omega) * (self.pad_width**2 / 12.0)

    def static_stiffness(self) -> float:
        return float(np.real(self.vertical_stiffness(0.0)))


@dataclass(frozen=True)
class DoubleLayer:
    """Pad k_r*, sleeper mass M_s (kg, per rail), ballast/subgrade k_sb* (per rail seat).

    k_v = k_r* (k_sb* − M_s ω²)/(k_r* + k_sb* − M_s ω²) (the paper's Eq. 24, docs/physics.md). The
    roll restraint is that of the pad alone (the sleeper does not roll about the rail axis).
    """

    pad: Kelvin | Zener | Hysteretic
    sleeper_mass: float
    ballast: Kelvin | Zener | Hysteretic
    pad_width: float = 0.15

    def __post_init__(self):
        object.__setattr__(self, "sleeper_mass", v.positive("sleeper.mass", self.sleeper_mass))
        object.__setattr__(self, "pad_width", v.nonnegative("pad.width", self.pad_width))

    @property
    def causal(self) -> bool:
        return self.pad.causal and self.ballast.causal

    def vertical_stiffness(self, omega):
        w = np.asarray(omega, dtype=float)
        kr = self.pad.stiffness(w)
        kb = self.ballast.stiffness(w) - self.sleeper_mass * w**2
        return kr * kb / (kr + kb)

    def roll_stiffness(self, omega):
        return self.pad.stiffness(omega) * (self.pad_width**2 / 12.0)

    def static_stiffness(self) -> float:
        return float(np.real(self.vertical_stiffness(0.0)))


# --------------------------------------------------------------------------------------------
# Track
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Track:
    """A rail on periodic discrete supports along a horizontal circle.

    spacing in m (support pitch along the arc); radius in m (signed: the sign of the curvature;
    ``math.inf`` for a straight track). Supports sit at s = n · spacing.
    """

    rail: RailSection
    support: DirectFixation | DoubleLayer
    spacing: float
    radius: float = math.inf

    def __post_init__(self):
        object.__setattr__(self, "spacing", v.positive("track.spacing", self.spacing))
        r = float(self.radius)
        if math.isnan(r) or r == 0.0 or (math.isfinite(r) and abs(r) < 1.0 * self.spacing):
            raise v.ParameterError(
                f"track.radius_m = {self.radius!r} is invalid: must be a nonzero number with "
                f"|radius| >= spacing ({self.spacing:g} m), or inf for a straight track"
            )
        object.__setattr__(self, "radius", r)

    @property
    def curvature(self) -> float:
        """kappa = 1/R in 1/m (0 for a straight track)."""
        return 0.0 if math.isinf(self.radius) else 1.0 / self.radius

    def with_(self, **changes) -> "Track":
        return replace(self, **changes)


#: The paper's train speed on the metro curve (m/s): 50 km/h.
METRO_SPEED_M_S = 50.0 / 3.6
#: Distance between the two rails' contact points (m) on standard gauge (1435 mm): the reference
#: width of cant (h = 11.8 V²/R) and 2 b0 of a wheelset.
RAIL_DISTANCE_M = 1.5


def metro_direct_fixation(radius: float = 400.0) -> Track:
    """The paper's metro track: CHN60, direct fixation 0.625 m, k_r = 4.2 MN/m, c_r = 0.05 MN·s/m."""
    return Track(CHN60, DirectFixation(Kelvin(4.2e6, 0.05e6)), spacing=0.625, radius=radius)


def ballasted_double_layer(radius: float = math.inf) -> Track:
    """A typical ballasted track on CHN60: pad 100 MN/m + 15 kN·s/m, half-sleeper 150 kg,
    ballast 60 MN/m + 50 kN·s/m per rail seat, sleepers 0.6 m apart (values of the order used by
    Zhai and Knothe & Grassie for concrete-sleeper track)."""
    return Track(
        CHN60,
        DoubleLayer(Kelvin(100e6, 15e3), 150.0, Kelvin(60e6, 50e3)),
        spacing=0.6,
        radius=radius,
    )


TRACK_PRESETS = {
    "metro_direct_fixation": metro_direct_fixation,
    "ballasted_double_layer": ballasted_double_layer,
}
