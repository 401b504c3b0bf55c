"""Electrophysiology of the left heart: LV wall (tets) and LA wall (triangles), Bachmann and His
stimuli, Nash–Panfilov active tension per element.

Usage::

    from solver.geometry import left_heart
    from solver.electrophysiology import HeartEP, HeartEPParameters
    heart = left_heart(spacing_mm=2.0)
    ep = HeartEP(heart)                       # HeartEPParameters() defaults
    for each coupling step dt (ms):
        ep.step(dt)                           # or ep.advance_to(t_ms)
        Ta = ep.tension_kPa()                 # {"lv": (n_tets,), "la": (n_triangles,)} kPa
        solid.advance(dt * 1e-3, Ta_kPa=Ta["lv"])      # TetSolid.from_mesh(heart.myocardium)
        F_la = active_nodal_forces(x_la_mm, heart.la_wall.cells, fibres_la, Ta["la"], 2.0)
    ep.activation_times()                     # {"lv": (n_lv_nodes,), "la": (n_la_nodes,)} ms
    np.savez(path, **ep.state); ep.restore(dict(np.load(path)))   # checkpoint / resume

What follows the paper (Sec. 2) and what does not.

- Sites. The sinoatrial and AV nodes are outside the domain, so, as in the paper, the LA is
  excited at the Bachmann bundle (a patch of LA wall near the roof on the aortic (anterior) side,
  at ``bachmann_polar_deg`` / ``bachmann_azimuth_deg`` in the LA frame of
  :func:`~solver.geometry.left_heart.left_heart`: polar angle from the mitral axis, azimuth 0 towards
  the aorta) at the start of every beat, and the LV at the His bundle (a patch of septal endocardium,
  azimuth ``his_azimuth_deg`` about the LV axis, 0 = the aortic side, which the septum bounds; at
  ``his_s`` of the way from apex to base) after the atrioventricular delay ``av_delay_ms``. The paper
  gives no number for the delay; the default 160 ms is the package's PR interval
  (:data:`~solver.electrophysiology.stimulus.DEFAULT_DELAYS_ms`, physiological 120–200 ms).
  Both repeat every ``60000 / heart_rate_bpm`` ms (60 bpm, the paper's rate).
- Purkinje network. Not modelled as a network: the elements whose mean transmural coordinate is
  below ``purkinje_depth`` (0.2 of the wall: the first tet layer at 2–3 mm, about two thirds of it at
  4 mm) conduct ``purkinje_factor`` (8) times faster, a fast endocardial layer, so the His stimulus
  spreads over the endocardium at about 2 m/s and the wall activates from the inside out, as the
  paper's "after about 100 ms the whole ventricle is electrically activated". Without it the
  myocardium alone needs about twice as long (docs/electrophysiology.md, "Limits").
- Tissue model. Monodomain (the paper solves the bidomain; with equal anisotropy ratios of the
  intra- and extracellular conductivities the two are identical, :mod:`.tissue`), vertex-centred
  finite volumes on the structural mesh, fibre-aligned transversely isotropic diffusivity
  (``*_anisotropy_ratio`` = longitudinal / transverse): LV the model's calibrated 0.50 mm²/ms
  (about 0.7 m/s along the fibres) and ratio 4; LA 1.0 mm²/ms and ratio 2 (about 1 and 0.7 m/s:
  atrial muscle conducts faster and less anisotropically; with the LV's values the LA wall, whose
  fibres run round its axis, needs 150–190 ms from the roof to the annulus, longer than the AV
  delay, instead of 75–85 ms). Ionic model Mitchell–Schaeffer by default:
  TNNP (the paper's) needs node spacings <= 0.25 mm to propagate, far below the 2–4 mm of the
  Lagrangian meshes (docs/electrophysiology.md); any registered name is accepted.
- Time stepping. Each tissue runs its own step (``lv_dt_ms``, ``la_dt_ms``, explicit diffusion, sub-cycled
  by :class:`~.tissue.Monodomain` when the step exceeds 0.9 of its Gershgorin limit, see
  :attr:`HeartEP.stability_limits_ms`), in blocks of ``update_interval_ms`` that start on a fixed
  grid ``k * update_interval_ms``. After each block the tensions advance by the block (exact at the
  block-end potential) and the potentials are checked for NaN. ``advance_to(t)`` runs every block
  that ends at or before ``t``: the visible state (:attr:`HeartEP.time_ms`) lags the requested time by
  less than one block, and the result does not depend on how the caller splits time (restoring a
  checkpoint and continuing equals an uninterrupted run bit for bit).

Units: mm, ms, mV, kPa, like the rest of the package; the meshes are those of the
:class:`~solver.geometry.left_heart.LeftHeart` (``myocardium``, ``la_wall``), so tensions align with
their cells (and with :meth:`~solver.structure.solid.TetSolid.from_mesh` of the myocardium).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np

from solver.errors import InputError, SolverDiverged

from .ionic import get_ionic_model
from .meshes import SimplexMesh
from .operators import explicit_stability_limit
from .stimulus import DEFAULT_DELAYS_ms, StimulusProtocol, StimulusSite
from .tension import ActiveTension, NashPanfilovParams
from .tissue import Conductivity, Monodomain

if TYPE_CHECKING:
    from solver.geometry.left_heart import LeftHeart, LeftHeartParameters

TISSUES = ("lv", "la")
#: tracking and state arrays of a tissue saved in :attr:`HeartEP.state`
_TISSUE_ARRAYS = ("V", "S", "lat", "apd", "vlast", "vmin", "vmax", "n_act")


@dataclass(frozen=True)
class HeartEPParameters:
    """Electrophysiology set-up of the left heart (ms, mm, degrees, mm²/ms)."""

    #: delay of the His-bundle stimulus after the Bachmann-bundle one (PR interval), ms
    av_delay_ms: float = DEFAULT_DELAYS_ms["his_bundle"]
    heart_rate_bpm: float = 60.0
    # ionic models and diffusivities (None: the model's calibrated longitudinal value, ~0.7 m/s; the
    # atrium conducts faster and less anisotropically, ~1 m/s along and ~0.7 m/s across its fibres)
    lv_ionic_model: str = "mitchell_schaeffer"
    la_ionic_model: str = "mitchell_schaeffer"
    lv_d_longitudinal_mm2_per_ms: float | None = None
    la_d_longitudinal_mm2_per_ms: float | None = 1.0
    lv_anisotropy_ratio: float = 4.0
    la_anisotropy_ratio: float = 2.0
    # fast endocardial layer standing in for the Purkinje network
    purkinje_factor: float = 8.0
    purkinje_depth: float = 0.2
    # His bundle: septal LV endocardium
    his_azimuth_deg: float = 0.0
    his_s: float = 0.55
    his_radius_mm: float = 6.0
    # Bachmann bundle: LA roof, anterior (aortic) side
    bachmann_polar_deg: float = 30.0
    bachmann_azimuth_deg: float = 0.0
    bachmann_radius_mm: float = 5.0
    # stimulus pulse (both sites)
    stimulus_amplitude_uA_per_uF: float = 60.0
    stimulus_duration_ms: float = 2.0
    # time stepping
    lv_dt_ms: float = 0.05
    la_dt_ms: float = 0.05
    update_interval_ms: float = 0.25
    # Nash–Panfilov tension (the atrium uses the ventricular calibration: no atrial data here)
    lv_tension: NashPanfilovParams = field(default_factory=NashPanfilovParams)
    la_tension: NashPanfilovParams = field(default_factory=NashPanfilovParams)

    def __post_init__(self) -> None:
        self.validate()

    @property
    def period_ms(self) -> float:
        return 60000.0 / self.heart_rate_bpm if self.heart_rate_bpm > 0 else 0.0

    def validate(self) -> None:
        """Raise :class:`InputError` naming the first offending field."""
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.endswith("_tension"):
                if not isinstance(v, NashPanfilovParams):
                    raise InputError(f"{f.name} must be NashPanfilovParams.", field=f.name)
                continue
            if f.name.endswith("_ionic_model"):
                try:
                    get_ionic_model(v)
                except (KeyError, TypeError):
                    raise InputError(f"{f.name}: unknown ionic model {v!r}.", field=f.name) from None
                continue
            if v is None and f.name.endswith("_d_longitudinal_mm2_per_ms"):
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(f"{f.name} must be a finite number.", field=f.name)
        positive = ("lv_d_longitudinal_mm2_per_ms", "la_d_longitudinal_mm2_per_ms", "his_radius_mm",
                    "bachmann_radius_mm", "stimulus_amplitude_uA_per_uF", "stimulus_duration_ms",
                    "lv_dt_ms", "la_dt_ms", "update_interval_ms")
        for name in positive:
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise InputError(f"{name} must be > 0.", field=name)
        for name in ("av_delay_ms", "heart_rate_bpm"):
            if getattr(self, name) < 0:
                raise InputError(f"{name} must be >= 0.", field=name)
        for name in ("lv_anisotropy_ratio", "la_anisotropy_ratio", "purkinje_factor"):
            if getattr(self, name) < 1.0:
                raise InputError(f"{name} must be >= 1.", field=name)
        if not 0.0 <= self.purkinje_depth < 1.0:
            raise InputError("purkinje_depth must be in [0, 1).", field="purkinje_depth")
        if not 0.0 <= self.his_s <= 1.0:
            raise InputError("his_s must be in [0, 1] (apex to base).", field="his_s")
        if not 0.0 <= self.bachmann_polar_deg < 90.0:
            raise InputError("bachmann_polar_deg must be in [0, 90) (the LA roof).",
                             field="bachmann_polar_deg")
        if self.period_ms > 0 and self.av_delay_ms + self.stimulus_duration_ms >= self.period_ms:
            raise InputError("av_delay_ms must end within the heart period (60000 / heart_rate_bpm).",
                             field="av_delay_ms")
        for name in ("lv_dt_ms", "la_dt_ms"):
            ratio = self.update_interval_ms / getattr(self, name)
            if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise InputError(f"update_interval_ms must be a whole multiple of {name}.",
                                 field="update_interval_ms")


class HeartEP:
    """LV and LA tissues of a :class:`~solver.geometry.left_heart.LeftHeart`, their stimuli and
    active tensions (see the module docstring). Attributes: ``lv`` and ``la``
    (:class:`~.tissue.Monodomain`), ``lv_tension``, ``la_tension`` (:class:`~.tension.ActiveTension`),
    ``his_nodes``, ``bachmann_nodes``, ``purkinje_cells`` (bool per LV tet)."""

    def __init__(self, heart: LeftHeart, params: HeartEPParameters | None = None):
        p = params if params is not None else HeartEPParameters()
        if not isinstance(p, HeartEPParameters):
            raise InputError("params must be HeartEPParameters.", field="params")
        myo = getattr(heart, "myocardium", None)
        la = getattr(heart, "la_wall", None)
        if not (isinstance(myo, SimplexMesh) and myo.cells.shape[1] == 4
                and {"transmural", "s", "phi"} <= set(myo.node_fields)):
            raise InputError("heart.myocardium must be a tetrahedral SimplexMesh with the node fields "
                             "transmural, s and phi (from left_heart).", field="heart")
        if not (isinstance(la, SimplexMesh) and la.cells.shape[1] == 3):
            raise InputError("heart.la_wall must be a triangle SimplexMesh.", field="heart")
        self.params = p
        self.heart = heart
        self.lv_mesh, self.la_mesh = myo, la
        self.his_nodes = self._his_nodes(myo)
        self.bachmann_nodes = self._bachmann_nodes(la, heart.params)
        t_cell = myo.node_fields["transmural"][myo.cells].mean(axis=1)
        self.purkinje_cells = t_cell < p.purkinje_depth
        scale = np.where(self.purkinje_cells, p.purkinje_factor, 1.0)
        amp, dur = p.stimulus_amplitude_uA_per_uF, p.stimulus_duration_ms
        his = StimulusSite("his_bundle", self.his_nodes, amp, dur, p.av_delay_ms)
        bach = StimulusSite("bachmann_bundle", self.bachmann_nodes, amp, dur, 0.0)
        self.lv = Monodomain(myo, p.lv_ionic_model,
                             self._conductivity(p.lv_ionic_model, p.lv_d_longitudinal_mm2_per_ms,
                                                p.lv_anisotropy_ratio),
                             p.lv_dt_ms, StimulusProtocol((his,), p.heart_rate_bpm), conductivity_scale=scale)
        self.la = Monodomain(la, p.la_ionic_model,
                             self._conductivity(p.la_ionic_model, p.la_d_longitudinal_mm2_per_ms,
                                                p.la_anisotropy_ratio),
                             p.la_dt_ms, StimulusProtocol((bach,), p.heart_rate_bpm))
        self.lv_tension = ActiveTension(myo.cells, p.lv_tension)
        self.la_tension = ActiveTension(la.cells, p.la_tension)
        #: explicit diffusion limits (ms) of the two tissues (Gershgorin bound, as Monodomain uses it)
        self.stability_limits_ms = {"lv": explicit_stability_limit(self.lv.K, self.lv.mass),
                                    "la": explicit_stability_limit(self.la.K, self.la.mass)}
        #: diffusion substeps per tissue step
        self.substeps = {"lv": self.lv.n_sub, "la": self.la.n_sub}
        self._block = 0            # blocks of update_interval_ms done
        self._requested = 0.0      # the caller's clock (step accumulates it)

    # ---- set-up helpers -----------------------------------------------------------------------
    @staticmethod
    def _conductivity(model: str, d_long: float | None, ratio: float) -> Conductivity:
        if d_long is None:
            return Conductivity.for_model(model, ratio)
        return Conductivity(d_long, d_long / ratio)

    def _his_nodes(self, myo: SimplexMesh) -> np.ndarray:
        p = self.params
        t, s, phi = (myo.node_fields[k] for k in ("transmural", "s", "phi"))
        endo = np.nonzero(t == 0.0)[0]
        # target: the endocardial point at (his_s, his_azimuth) in the wall coordinates
        az = math.radians(p.his_azimuth_deg)
        ring = endo[np.argmin(np.abs(s[endo] - p.his_s))]
        on_ring = endo[np.abs(s[endo] - s[ring]) < 1e-12]
        dphi = np.abs(np.angle(np.exp(1j * (phi[on_ring] - az))))
        target = myo.points[on_ring[np.argmin(dphi)]]
        d = np.linalg.norm(myo.points[endo] - target, axis=1)
        nodes = endo[d <= p.his_radius_mm]
        return np.sort(nodes if nodes.size else endo[[int(np.argmin(d))]]).astype(np.int64)

    def _bachmann_nodes(self, la: SimplexMesh, hp: LeftHeartParameters) -> np.ndarray:
        p = self.params
        th, az = math.radians(p.bachmann_polar_deg), math.radians(p.bachmann_azimuth_deg)
        q = np.array([math.sin(th) * math.cos(az), math.sin(th) * math.sin(az), math.cos(th)])
        scale = np.array([hp.la_equatorial_semi_axis_mm, hp.la_equatorial_semi_axis_mm,
                          hp.la_polar_semi_axis_mm])
        frame = np.stack([hp.mitral_e1, np.array([0.0, 1.0, 0.0]), hp.mitral_axis])
        target = hp.la_centre_mm + (q / np.linalg.norm(q / scale)) @ frame
        d = np.linalg.norm(la.points - target, axis=1)
        nodes = np.nonzero(d <= p.bachmann_radius_mm)[0]
        return np.sort(nodes if nodes.size else np.array([int(np.argmin(d))])).astype(np.int64)

    # ---- stepping -----------------------------------------------------------------------------
    @property
    def time_ms(self) -> float:
        """Time of the visible state (a whole number of update intervals)."""
        return self._block * self.params.update_interval_ms

    def step(self, dt_ms: float) -> None:
        """Advance the caller's clock by ``dt_ms`` (any size) and run the blocks it completes."""
        if not (math.isfinite(dt_ms) and dt_ms >= 0):
            raise InputError("dt_ms must be finite and >= 0.", field="dt_ms")
        self.advance_to(self._requested + dt_ms)

    def advance_to(self, t_ms: float) -> None:
        """Run every update block that ends at or before ``t_ms``."""
        if not math.isfinite(t_ms):
            raise InputError("t_ms must be finite.", field="t_ms")
        self._requested = max(self._requested, float(t_ms))
        dT = self.params.update_interval_ms
        n_end = int(math.floor(self._requested / dT + 1e-9))
        while self._block < n_end:
            self._advance_block()

    def _advance_block(self) -> None:
        dT = self.params.update_interval_ms
        t0 = self._block * dT
        for name, tissue, tension in (("lv", self.lv, self.lv_tension), ("la", self.la, self.la_tension)):
            tissue.t = t0
            tissue.advance(dT)
            if not np.isfinite(tissue.V).all():
                raise SolverDiverged(f"{name} potential is not finite after t = {t0 + dT:.3f} ms.",
                                     time_s=1e-3 * (t0 + dT), cause="nan")
            tension.step(tissue.V, dT)
        self._block += 1
        self.lv.t = self.la.t = self._block * dT

    def reset_tracking(self) -> None:
        """Forget activation times and APDs of both tissues (call at a beat start, when the tissue
        is at rest, for per-beat maps; otherwise :meth:`activation_times` holds the latest beat's)."""
        self.lv.reset_tracking()
        self.la.reset_tracking()

    # ---- outputs ------------------------------------------------------------------------------
    def potentials_mV(self) -> dict[str, np.ndarray]:
        """Transmembrane potential per node (read-only views)."""
        return {"lv": _readonly(self.lv.V), "la": _readonly(self.la.V)}

    def tension_kPa(self) -> dict[str, np.ndarray]:
        """Active fibre tension T_a per element: ``"lv"`` per myocardium tet, ``"la"`` per LA wall
        triangle (read-only views of arrays updated in place; copy to keep)."""
        return {"lv": _readonly(self.lv_tension.Ta_kPa), "la": _readonly(self.la_tension.Ta_kPa)}

    def activation_times(self) -> dict[str, np.ndarray]:
        """Local activation time per node (ms, absolute; the latest beat's upward -40 mV crossing,
        NaN where not yet activated): ``"lv"`` per myocardium node, ``"la"`` per LA wall node."""
        return {"lv": self.lv.lat.copy(), "la": self.la.lat.copy()}

    def activation_summary(self) -> dict[str, float]:
        """First and last activation (ms) and activated fraction of each tissue, and the LV total
        activation time (last minus first LV activation)."""
        out: dict[str, float] = {}
        for name, lat in self.activation_times().items():
            ok = np.isfinite(lat)
            out[f"{name}_first_ms"] = float(lat[ok].min()) if ok.any() else math.nan
            out[f"{name}_last_ms"] = float(lat[ok].max()) if ok.any() else math.nan
            out[f"{name}_activated_fraction"] = float(ok.mean())
        out["lv_total_activation_ms"] = out["lv_last_ms"] - out["lv_first_ms"]
        out["la_total_activation_ms"] = out["la_last_ms"] - out["la_first_ms"]
        return out

    # ---- checkpointing ------------------------------------------------------------------------
    @property
    def state(self) -> dict[str, np.ndarray]:
        """Everything needed to resume (copies): ``"block"``, ``"requested_ms"``, and per tissue
        ``"<lv|la>/<V|S|lat|apd|vlast|vmin|vmax|n_act|Ta>"``. Keys with "/" map to HDF5 groups."""
        out: dict[str, np.ndarray] = {"block": np.array(self._block, dtype=np.int64),
                                      "requested_ms": np.array(self._requested)}
        for name, tissue, tension in (("lv", self.lv, self.lv_tension), ("la", self.la, self.la_tension)):
            for a in _TISSUE_ARRAYS:
                out[f"{name}/{a}"] = getattr(tissue, a).copy()
            out[f"{name}/Ta"] = tension.Ta_kPa.copy()
        return out

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """Load a :attr:`state` taken from a HeartEP of the same heart and parameters."""
        for key in ("block", "requested_ms"):
            if key not in state or np.shape(state[key]) != ():
                raise InputError(f"state[{key!r}] is missing or not a scalar.", field=key)
        todo = []
        for name, tissue, tension in (("lv", self.lv, self.lv_tension), ("la", self.la, self.la_tension)):
            targets = [(a, getattr(tissue, a)) for a in _TISSUE_ARRAYS] + [("Ta", tension.Ta_kPa)]
            for a, arr in targets:
                key = f"{name}/{a}"
                if key not in state:
                    raise InputError(f"state[{key!r}] is missing.", field=key)
                val = np.asarray(state[key])
                if val.shape != arr.shape:
                    raise InputError(f"state[{key!r}] has shape {val.shape}, expected {arr.shape}.",
                                     field=key)
                todo.append((arr, val))
        for arr, val in todo:
            np.copyto(arr, val)
        self._block = int(state["block"])
        self._requested = float(state["requested_ms"])
        self.lv.t = self.la.t = self.time_ms


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v
