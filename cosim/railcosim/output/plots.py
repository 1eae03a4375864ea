"""Plots of a co-simulation result (PNG): what a track engineer looks at first."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from .. import cases


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


#: Highest 1/3-octave band (Hz) in which the rail's acceleration is verified against the exact
#: solution (tests/fmu/test_fidelity.py); the spectrum plot shades the bands above it.
VERIFIED_UP_TO_HZ = 2500.0

#: Points drawn per line at most: the signals are decimated to their min/max envelope per pixel
#: column for drawing only (the analysis always uses every sample).
DRAW_POINTS = 4000


def _edges(length: int, bins: int) -> np.ndarray:
    return np.linspace(0, length, bins + 1).astype(np.intp)[:-1]


def envelope(t: np.ndarray, *ys: np.ndarray, n: int = DRAW_POINTS):
    """(t, y1, y2, ...) for drawing: each signal's minimum and maximum over n/2 bins of (nearly)
    equal length, every sample in one bin (the peaks stay), or the signals as they are when short."""
    t = np.asarray(t)
    if len(t) <= n:
        return (t, *ys)
    idx = _edges(len(t), n // 2)
    tm = np.add.reduceat(t, idx) / np.diff(np.r_[idx, len(t)])
    out = [np.repeat(tm, 2)]
    for y in ys:
        y = np.asarray(y)
        lo, hi = np.minimum.reduceat(y, idx), np.maximum.reduceat(y, idx)
        out.append(np.c_[lo, hi].ravel())
    return tuple(out)


def band(t: np.ndarray, lo: np.ndarray, hi: np.ndarray, n: int = DRAW_POINTS):
    """(t, lo, hi) for drawing a band: the minimum of lo and the maximum of hi over n bins."""
    t = np.asarray(t)
    if len(t) <= n:
        return t, lo, hi
    idx = _edges(len(t), n)
    return (np.add.reduceat(t, idx) / np.diff(np.r_[idx, len(t)]), np.minimum.reduceat(np.asarray(lo), idx),
            np.maximum.reduceat(np.asarray(hi), idx))


def car_passing_times(case: dict) -> np.ndarray:
    """Times (s) at which the centre of each car passes the observation point."""
    from curvedrail.vehicle import VehicleModel

    model = VehicleModel(cases.train_from(case))
    V = float(case.get("train", {}).get("speed_m_per_s", 50 / 3.6))
    x_obs = float(case.get("observation", {}).get("position_m", 0.0))
    off = model.wheel_offsets_m.reshape(-1, 4).mean(axis=1)     # car centres behind the front wheel
    return (x_obs - (cases.front_position(case) - off)) / V


def plot_simulation(out_dir: Path, cols: dict, summary: dict, bands, case: dict, reference=None,
                    bands_lateral=None) -> list[Path]:
    """acceleration.png, spectrum.png (with ``reference``, the constant-load levels in the same
    bands, as a second curve), contact_forces.png in out_dir; lateral.png for the rail in both
    planes (``bands_lateral``: the head's lateral acceleration in the run's bands)."""
    plt = _plt()
    out_dir = Path(out_dir)
    t = cols["time_s"]
    paths = []
    # 1. rail acceleration at the observation point, one signature per car
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax[0].plot(*envelope(t, cols["obs_a_m_per_s2"]), lw=0.6)
    ax[0].set_ylabel("rail acceleration (m/s²)")
    for k, tc in enumerate(car_passing_times(case)):
        ax[0].axvline(tc, color="k", alpha=0.25, lw=0.8)
        ax[0].text(tc, ax[0].get_ylim()[1] * 0.9, f"car {k + 1}", ha="center", fontsize=8)
    ax[0].set_title(f"{case.get('name')}: vertical rail acceleration at s = "
                    f"{case.get('observation', {}).get('position_m', 0.0)} m (positive down)", fontsize=10)
    ax[1].plot(*envelope(t, cols["obs_u_m"] * 1e3), lw=0.8)
    ax[1].set_ylabel("rail displacement (mm)")
    ax[1].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out_dir / "acceleration.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    # 2. 1/3-octave spectrum
    if bands is not None:
        fig, ax = plt.subplots(figsize=(10, 4.5))
        ok = np.isfinite(bands.level_dB)
        x = np.arange(ok.sum())
        ax.bar(x, bands.level_dB[ok], color="tab:blue", label="co-simulation (vehicle dynamics, contact forces)")
        if reference is not None:
            ax.plot(x, np.asarray(reference.level_dB)[ok], "k_-", ms=14, mew=2, lw=0.8,
                    label="exact moving-load solution, constant static wheel loads")
        hi = np.asarray(bands.bands.centre_Hz)[ok] > VERIFIED_UP_TO_HZ * 1.01
        if hi.any():
            ax.axvspan(x[hi][0] - 0.5, x[-1] + 0.5, color="0.85", zorder=0,
                       label=f"above {VERIFIED_UP_TO_HZ / 1000:g} kHz: the rail model is not verified")
        lv = np.asarray(bands.level_dB)[ok]
        ax.set_ylim(max(0.0, np.nanmin(lv) - 10.0), np.nanmax(lv) + 16.0)
        ax.legend(loc="upper left", fontsize=8)
        ax.set_xticks(x)
        ax.set_xticklabels(np.array(bands.bands.label)[ok], rotation=90, fontsize=7)
        ax.set_xlabel("1/3-octave band centre frequency (Hz)")
        ax.set_ylabel("L_a (dB re 1e-6 m/s²)")
        ax.set_title("Rail acceleration at the observation point, 1/3-octave bands\n" + bands.averaging, fontsize=8)
        ax.grid(alpha=0.3, axis="y")
        fig.tight_layout()
        paths.append(out_dir / "spectrum.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    # 3. contact forces
    F = {k: v for k, v in cols.items() if k.startswith("F_contact_")}
    if F:
        fig, ax = plt.subplots(2, 1, figsize=(10, 6))
        arr = np.array(list(F.values()))
        for k, (name, v) in enumerate(F.items()):
            if k < 4:
                ax[0].plot(*envelope(t, v / 1e3), lw=0.6, label=f"wheel {name.split('_')[2]}")
        ax[0].legend(fontsize=8, ncol=4)
        ax[0].set_ylabel("contact force (kN)")
        ax[0].set_title("Contact forces: first car (top), all wheels min/mean/max (bottom)", fontsize=10)
        te, lo, hi = band(t, arr.min(0) / 1e3, arr.max(0) / 1e3)
        ax[1].fill_between(te, lo, hi, alpha=0.3)
        ax[1].plot(*envelope(t, arr.mean(0) / 1e3), lw=0.8)
        ax[1].set_ylabel("contact force (kN)")
        ax[1].set_xlabel("time (s)")
        for a in ax:
            a.grid(alpha=0.3)
        fig.tight_layout()
        paths.append(out_dir / "contact_forces.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    # 4. the rail in both planes: lateral motion at the observation point and under the first wheel
    if "obs_ay_m_per_s2" in cols:
        paths.append(_plot_lateral(plt, out_dir, cols, bands_lateral, case))
    return paths


def _plot_lateral(plt, out_dir: Path, cols: dict, lat, case: dict) -> Path:
    """lateral.png: the rail head's lateral acceleration and displacement at the observation point
    (and under wheel 1), and ``lat``, the acceleration's 1/3-octave bands over the pass-by."""
    t = cols["time_s"]
    fig, ax = plt.subplots(3, 1, figsize=(10, 8.5))
    ax[0].plot(*envelope(t, cols["obs_ay_m_per_s2"]), lw=0.6)
    ax[0].set_ylabel("lateral acceleration (m/s²)")
    ax[0].set_title(f"{case.get('name')}: lateral motion of the rail head at s = "
                    f"{case.get('observation', {}).get('position_m', 0.0)} m (positive outward)", fontsize=10)
    ax[1].plot(*envelope(t, cols["obs_uy_m"] * 1e3), lw=0.8, label="at the observation point")
    if "uy_rail_1_m" in cols:
        ax[1].plot(*envelope(t, cols["uy_rail_1_m"] * 1e3), lw=0.8, label="under wheel 1")
    ax[1].legend(fontsize=8)
    ax[1].set_ylabel("lateral displacement (mm)")
    ax[1].set_xlabel("time (s)")
    if lat is not None:
        ok = np.isfinite(lat.level_dB)
        x = np.arange(ok.sum())
        ax[2].bar(x, lat.level_dB[ok], color="tab:orange")
        ax[2].set_xticks(x)
        ax[2].set_xticklabels(np.array(lat.bands.label)[ok], rotation=90, fontsize=7)
        ax[2].set_xlabel("1/3-octave band centre frequency (Hz)")
        ax[2].set_ylabel("L_a lateral (dB re 1e-6 m/s²)")
        lv = lat.level_dB[ok]
        ax[2].set_ylim(max(0.0, np.nanmin(lv) - 10.0), np.nanmax(lv) + 6.0)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    path = out_dir / "lateral.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_child(conn, args) -> None:
    """The forked child of :class:`PlotJob`: the plots, then None or the error's repr to the parent."""
    try:
        plot_simulation(*args)
        conn.send(None)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which keeps its results
        conn.send(repr(exc))
    finally:
        conn.close()


class PlotJob:
    """:func:`plot_simulation` beside the caller's own work: in a forked child process on Linux (the
    child gets the result columns without a copy and leaves without the interpreter's teardown),
    at :meth:`finish` in this process elsewhere and in daemonic processes (Dask's workers). A failure in the child cannot touch the caller's
    results; :meth:`finish` returns it as text."""

    def __init__(self, out_dir: Path, cols: dict, summary: dict, bands, case: dict, reference=None,
                 bands_lateral=None):
        self._args = (out_dir, cols, summary, bands, case, reference, bands_lateral)
        self._t0 = time.perf_counter()
        self._proc = None
        self.wall_s = 0.0           #: from the start to the last plot (s)
        import multiprocessing

        # a daemonic process (a Dask worker's, a sweep point's) may not start children
        if sys.platform.startswith("linux") and not multiprocessing.current_process().daemon:
            ctx = multiprocessing.get_context("fork")
            try:
                self._conn, child = ctx.Pipe(duplex=False)
                self._proc = ctx.Process(target=_plot_child, args=(child, self._args), daemon=True, name="plots")
                self._proc.start()
                child.close()
            except (OSError, AssertionError):   # no process to be had: plot in this one at finish()
                self._proc = None

    def finish(self) -> str | None:
        """Wait for the plots; None, or the error (text) that stopped them."""
        if self._proc is None:
            try:
                plot_simulation(*self._args)
                err = None
            except Exception as exc:  # a plotting problem must not lose the results
                err = repr(exc)
        else:
            try:
                err = self._conn.recv()
            except EOFError:
                err = "no answer"
            self._proc.join()
            self._conn.close()
            if self._proc.exitcode != 0:
                err = f"the plotting process ended with exit code {self._proc.exitcode} ({err})"
        self.wall_s = time.perf_counter() - self._t0
        return err
