"""Wiggers diagram and PV loop as PNG (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

_EVENT_LABELS = {
    "mitral_open_s": "MO", "mitral_close_s": "MC", "aortic_open_s": "AO", "aortic_close_s": "AC",
}


def _save(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    os.replace(tmp, path)
    return path


def plot_wiggers(timeseries: dict[str, np.ndarray], events: dict[str, float], path: str | os.PathLike,
                 title: str = "") -> Path:
    """LA, LV and aortic pressure over the beat with LV volume below; valve events marked."""
    t = np.asarray(timeseries["t_s"])
    t = t - t[0]
    fig, (ax_p, ax_v) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True,
                                     gridspec_kw={"height_ratios": [2.2, 1]})
    ax_p.plot(t, timeseries["P_Ao_mmHg"], "--", color="#c0392b", lw=1.8, label="aortic")
    ax_p.plot(t, timeseries["P_LV_mmHg"], color="#1f4e79", lw=2.0, label="left ventricle")
    ax_p.plot(t, timeseries["P_LA_mmHg"], color="#27ae60", lw=1.6, label="left atrium")
    ax_p.set_ylabel("pressure (mmHg)")
    ax_p.legend(loc="upper right", frameon=False)
    ax_p.grid(alpha=0.25)
    ax_v.plot(t, timeseries["V_LV_mL"], color="#1f4e79", lw=1.8)
    ax_v.set_ylabel("LV volume (mL)")
    ax_v.set_xlabel("time in beat (s)")
    ax_v.grid(alpha=0.25)
    t0 = float(np.asarray(timeseries["t_s"])[0])
    for key, label in _EVENT_LABELS.items():
        if key in events:
            te = events[key] - t0
            for ax in (ax_p, ax_v):
                ax.axvline(te, color="0.5", lw=0.8, ls=":")
            ax_p.annotate(label, (te, ax_p.get_ylim()[1]), xytext=(2, -12), textcoords="offset points",
                          fontsize=8, color="0.3")
    if title:
        ax_p.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_pv_loop(timeseries: dict[str, np.ndarray], path: str | os.PathLike, title: str = "") -> Path:
    """LV pressure against LV volume over the beat."""
    fig, ax = plt.subplots(figsize=(5.5, 5.0))
    v = np.asarray(timeseries["V_LV_mL"])
    p = np.asarray(timeseries["P_LV_mmHg"])
    ax.plot(np.append(v, v[0]), np.append(p, p[0]), color="#1f4e79", lw=2.0)
    ax.set_xlabel("LV volume (mL)")
    ax.set_ylabel("LV pressure (mmHg)")
    ax.grid(alpha=0.25)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_flow_energy(timeseries: dict[str, np.ndarray], metrics: dict[str, float], path: str | os.PathLike,
                     title: str = "") -> Path:
    """The 3D levels' kinetic energy K(t) of the blood over the beat, with its systolic peak and its E
    and A waves marked where ``metrics`` has their times (:mod:`solver.metrics.beat3d`), and the mitral
    and aortic flows below."""
    t = np.asarray(timeseries["t_s"])
    t = t - t[0]
    fig, (ax_k, ax_q) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True,
                                     gridspec_kw={"height_ratios": [1.4, 1]})
    ke = np.asarray(timeseries["K_mJ"])
    ax_k.plot(t, ke, color="#8e44ad", lw=2.0)
    ax_k.set_ylabel("kinetic energy K (mJ)")
    ax_k.grid(alpha=0.25)
    for key, label in (("kinetic_energy_systolic_peak", "systole"), ("kinetic_energy_e", "E"),
                       ("kinetic_energy_a", "A")):
        tk = metrics.get(key + "_time_s")
        if tk is not None and np.isfinite(tk):
            ax_k.plot([tk], [float(np.interp(tk, t, ke))], "o", color="#2c3e50", ms=5)
            ax_k.annotate(label, (tk, float(np.interp(tk, t, ke))), xytext=(4, 4), textcoords="offset points",
                          fontsize=9)
    ax_q.plot(t, timeseries["Q_mitral_mL_per_s"], color="#27ae60", lw=1.6, label="mitral")
    ax_q.plot(t, timeseries["Q_aortic_mL_per_s"], color="#c0392b", lw=1.6, label="aortic")
    ax_q.axhline(0.0, color="0.5", lw=0.8)
    ax_q.set_ylabel("flow (mL/s)")
    ax_q.set_xlabel("time in beat (s)")
    ax_q.legend(loc="upper right", frameon=False)
    ax_q.grid(alpha=0.25)
    if title:
        ax_k.set_title(title)
    fig.tight_layout()
    return _save(fig, path)
