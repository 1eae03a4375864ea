"""Study: how much a shared sleeper couples the two rails of a ballasted double-layer track, which
the two-rail runs leave out (they build each rail on half a sleeper; docs/two-rails.md).

A rigid monoblock sleeper of length L (2.5 m) under both rails (rail seats at ±a, a = 0.75 m) on
ballast spread evenly under it: loads on the two rails split into a symmetric part (the sleeper
bounces: per rail seat half its mass m_s and half the ballast, the half-sleeper model) and an
antisymmetric part (the sleeper rolls: per seat the mass I_s/(2 a²) = m L²/(12 · 2 a²) · 2 and the
ballast k L²/(12 a²)). With H_s, H_a the rail's receptances of the two (curvedrail.track.periodic on the
ballasted preset, params.ballasted_double_layer), H_LL = (H_s + H_a)/2 and H_LR = (H_s − H_a)/2.
Printed: the largest |H_LR / H_LL| over 1 Hz–5 kHz and where, and the static ratio. Valid below
the sleeper's first bending mode (a rigid sleeper); a bending sleeper couples the rails more.

    PYTHONPATH=fmu_src python bench/sleeper_coupling.py
"""
import dataclasses

import numpy as np

from curvedrail.params import Kelvin, ballasted_double_layer
from curvedrail.track.periodic import PeriodicTrack

L, A = 2.5, 0.75                   # sleeper length, half the distance between the rail seats (m)


def main():
    t = ballasted_double_layer(400.0)
    sup = t.support
    m_eff = (2 * sup.sleeper_mass) * L ** 2 / 12 / (2 * A ** 2)      # the sleeper's roll per rail seat
    k_factor = L ** 2 / (12 * A ** 2)
    anti = dataclasses.replace(sup, sleeper_mass=m_eff,
                               ballast=Kelvin(sup.ballast.k * k_factor, sup.ballast.c * k_factor))
    f = np.geomspace(1.0, 5000.0, 400)
    sym, asym = PeriodicTrack(t, f), PeriodicTrack(t.with_(support=anti), f)
    print(f"antisymmetric part per rail seat: sleeper {m_eff:.1f} kg (symmetric {sup.sleeper_mass:.0f} kg), "
          f"ballast x {k_factor:.3f}")
    for xi, where in ((0.0, "above a support"), (0.5 * t.spacing, "mid-span")):
        Hs = np.asarray(sym.receptance([xi], xi)).ravel()
        Ha = np.asarray(asym.receptance([xi], xi)).ravel()
        ratio = np.abs(Hs - Ha) / np.abs(Hs + Ha)
        i = int(ratio.argmax())
        print(f"{where}: |H_LR / H_LL| at most {ratio[i]:.3f} at {f[i]:.0f} Hz, static {ratio[0]:.3f}")


if __name__ == "__main__":
    main()
