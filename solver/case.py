"""Clinical inputs of a simulation: the :class:`Case`.

A case is a frozen dataclass with units in its field names, validated on creation. Aortic
stenosis (AS) is given by exactly one of: a severity label (mapped to the paper's blocked
fractions 0, 0.30, 0.55, 0.80), a blocked fraction of the leaflets, or a target aortic valve
area (AVA, cm²). The paper's cases give AVA ≈ 2.6 cm² × (1 − blocked fraction).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field

from solver.errors import InputError

SEVERITY_BLOCKED_FRACTION: dict[str, float] = {
    "normal": 0.0,
    "mild": 0.30,
    "moderate": 0.55,
    "severe": 0.80,
}
#: Effective orifice area of the unblocked (normal) valve in the paper, cm².
NORMAL_AVA_CM2 = 2.6
#: Aortic annulus diameter of the paper's geometry, mm, and its area in cm².
ANNULUS_DIAMETER_MM = 20.0
ANNULUS_AREA_CM2 = math.pi * (ANNULUS_DIAMETER_MM / 20.0) ** 2
#: AVA range (cm²) of each guideline grade (REFERENCE.md), used to check a severity against an AVA.
SEVERITY_AVA_RANGE_CM2: dict[str, tuple[float, float]] = {
    "normal": (2.0, ANNULUS_AREA_CM2),
    "mild": (1.5, 2.0),
    "moderate": (1.0, 1.5),
    "severe": (0.0, 1.0),
}

BOUNDS = {
    "blocked_fraction": (0.0, 0.95),
    "ava_cm2": (0.1, ANNULUS_AREA_CM2),
    "stiffness_scale": (0.1, 100.0),
    "heart_rate_bpm": (30.0, 220.0),
    "systemic_resistance_mmHg_s_per_mL": (0.3, 5.0),
    "systemic_compliance_mL_per_mmHg": (0.2, 5.0),
}
THICKNESS_PROFILES = ("uniform", "graded")


def _check_range(name: str, value: float) -> None:
    lo, hi = BOUNDS[name]
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value!r}.", field=name)
    if not lo <= value <= hi:
        raise InputError(f"{name} must be between {lo:g} and {hi:g}, got {value:g}.", field=name)


@dataclass(frozen=True)
class Case:
    """Clinical inputs, validated on creation.

    Parameters
    ----------
    severity : {"normal", "mild", "moderate", "severe"} or None
        AS grade mapped to the paper's blocked fraction.
    blocked_fraction : float or None
        Fraction of the leaflet length frozen in the calcified band, 0–0.95.
    ava_cm2 : float or None
        Target aortic valve area (effective orifice area at peak systole), 0.1 cm² up to the
        annulus area (π cm² for the 20 mm annulus).
    stiffness_scale : float
        Leaflet stiffness relative to a healthy leaflet, 0.1–100.
    heart_rate_bpm : float
        30–220 bpm.
    systemic_resistance_mmHg_s_per_mL, systemic_compliance_mL_per_mmHg : float or None
        Optional afterload; the model's defaults (normal adult) when None.
    thickness_profile : {"uniform", "graded"}
        Leaflet thickness: uniform, or thickening towards the calcified band.
    """

    severity: str | None = None
    blocked_fraction: float | None = None
    ava_cm2: float | None = None
    stiffness_scale: float = 1.0
    heart_rate_bpm: float = 60.0
    systemic_resistance_mmHg_s_per_mL: float | None = None
    systemic_compliance_mL_per_mmHg: float | None = None
    thickness_profile: str = "uniform"
    _resolved_bf: float = field(default=0.0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.severity is not None and self.severity not in SEVERITY_BLOCKED_FRACTION:
            raise InputError(
                f"severity must be one of {', '.join(SEVERITY_BLOCKED_FRACTION)}, got {self.severity!r}.",
                field="severity",
            )
        if self.blocked_fraction is not None:
            _check_range("blocked_fraction", self.blocked_fraction)
        if self.ava_cm2 is not None:
            if isinstance(self.ava_cm2, (int, float)) and math.isfinite(self.ava_cm2) \
                    and self.ava_cm2 > ANNULUS_AREA_CM2:
                raise InputError(
                    f"ava_cm2 {self.ava_cm2:g} is above the annulus area ({ANNULUS_AREA_CM2:.2f} cm² "
                    f"for a {ANNULUS_DIAMETER_MM:g} mm annulus); a valve cannot open wider than its annulus.",
                    field="ava_cm2",
                )
            _check_range("ava_cm2", self.ava_cm2)
        _check_range("stiffness_scale", self.stiffness_scale)
        _check_range("heart_rate_bpm", self.heart_rate_bpm)
        for name in ("systemic_resistance_mmHg_s_per_mL", "systemic_compliance_mL_per_mmHg"):
            v = getattr(self, name)
            if v is not None:
                _check_range(name, v)
        if self.thickness_profile not in THICKNESS_PROFILES:
            raise InputError(
                f"thickness_profile must be one of {', '.join(THICKNESS_PROFILES)}, "
                f"got {self.thickness_profile!r}.",
                field="thickness_profile",
            )
        object.__setattr__(self, "_resolved_bf", self._resolve_blocked_fraction())

    def _resolve_blocked_fraction(self) -> float:
        sev, bf, ava = self.severity, self.blocked_fraction, self.ava_cm2
        if sev is not None and bf is not None:
            if abs(SEVERITY_BLOCKED_FRACTION[sev] - bf) > 1e-9:
                raise InputError(
                    f"severity {sev!r} means blocked_fraction {SEVERITY_BLOCKED_FRACTION[sev]:g}, "
                    f"which contradicts blocked_fraction {bf:g}; give one of them.",
                    field="blocked_fraction",
                )
        if bf is not None and ava is not None:
            implied = NORMAL_AVA_CM2 * (1.0 - bf)
            if abs(implied - ava) > 0.05:
                raise InputError(
                    f"blocked_fraction {bf:g} implies an AVA of {implied:.2f} cm², which contradicts "
                    f"ava_cm2 {ava:g}; give one of them.",
                    field="ava_cm2",
                )
        if sev is not None and ava is not None:
            lo, hi = SEVERITY_AVA_RANGE_CM2[sev]
            if not lo <= ava <= hi:
                raise InputError(
                    f"ava_cm2 {ava:g} is not a {sev} AVA (guideline range {lo:g}–{hi:.2f} cm²); "
                    f"the severity and the AVA disagree.",
                    field="ava_cm2",
                )
        if ava is not None:
            return min(max(1.0 - ava / NORMAL_AVA_CM2, 0.0), 0.95)
        if bf is not None:
            return float(bf)
        if sev is not None:
            return SEVERITY_BLOCKED_FRACTION[sev]
        return 0.0

    # --- derived quantities -------------------------------------------------------------
    @property
    def resolved_blocked_fraction(self) -> float:
        """Blocked fraction the models use (from severity, blocked fraction or AVA)."""
        return self._resolved_bf

    @property
    def max_effective_orifice_area_cm2(self) -> float:
        """Largest effective orifice area the stenotic valve reaches (the 0D model's Aeff,max)."""
        if self.ava_cm2 is not None:
            return float(self.ava_cm2)
        return NORMAL_AVA_CM2 * (1.0 - self._resolved_bf)

    @property
    def label(self) -> str:
        if self.severity:
            return self.severity
        if self.ava_cm2 is not None:
            return f"AVA {self.ava_cm2:g} cm²"
        if self.blocked_fraction is not None:
            return f"blocked {self.blocked_fraction:g}"
        return "normal"

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("_resolved_bf", None)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Case:
        allowed = {k for k in cls.__dataclass_fields__ if not k.startswith("_")}
        unknown = set(d) - allowed
        if unknown:
            names = sorted(unknown)
            raise InputError(f"unknown case field(s): {', '.join(names)}.", field=names[0])
        return cls(**d)

    def canonical(self) -> dict:
        """The physically meaningful inputs, normalised: two cases that simulate the same thing
        have the same canonical form (a severity label and its blocked fraction hash alike)."""
        return {
            "max_eoa_cm2": round(self.max_effective_orifice_area_cm2, 9),
            "blocked_fraction": round(self._resolved_bf, 9),
            "stiffness_scale": round(float(self.stiffness_scale), 9),
            "heart_rate_bpm": round(float(self.heart_rate_bpm), 9),
            "systemic_resistance_mmHg_s_per_mL": None if self.systemic_resistance_mmHg_s_per_mL is None
            else round(float(self.systemic_resistance_mmHg_s_per_mL), 9),
            "systemic_compliance_mL_per_mmHg": None if self.systemic_compliance_mL_per_mmHg is None
            else round(float(self.systemic_compliance_mL_per_mmHg), 9),
            "thickness_profile": self.thickness_profile,
        }

    def content_hash(self, fidelity: str, solver_version: str, model: str = "") -> str:
        """SHA-256 of the canonical case, fidelity, solver version and the level's model fingerprint
        (:meth:`solver.fidelity.FidelityLevel.model_fingerprint`): the result's address."""
        doc = {"case": self.canonical(), "fidelity": fidelity, "solver_version": solver_version,
               "model": model}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()
