"""The finishing estimate: each part face's roughness Ra against finishing time, from the
face's shear power in the run and a coupon calibration (docs/finishing.md).

The model (config section ``finishing``): Ra falls exponentially from its initial value
Ra0 towards a plateau Ra∞, at a rate proportional to the shear power P the media put into
the face (W/m²: the face's Coulomb slip work over the measuring window, per second and per
area),

    Ra(t) = Ra∞ + (Ra0 − Ra∞)·exp(−t·P / (P_ref·τ_ref)),

where τ_ref is the time constant at the coupon's shear power P_ref. A coupon finished for a
time T at P_ref with the same media and compound, measured at Ra_T, fixes it:

    Ra_T = Ra∞ + (Ra0 − Ra∞)·exp(−T/τ_ref)  ⇒  τ_ref = T / ln((Ra0 − Ra∞)/(Ra_T − Ra∞)).

A face reaches a roughness Ra* (Ra∞ < Ra* ≤ Ra0) at t* = (P_ref·τ_ref/P)·ln((Ra0 − Ra∞)/
(Ra* − Ra∞)); a face the media never slid on (P = 0) never does (t* = ∞). A part counts as
finished when a share (``area_fraction``, 0.9 by default) of its area, weighted by face
area, has reached the target.

Everything here is SI: roughness in m, time in s, power in W/m², areas in m² (the config's
µm and hours are converted once, in :func:`calibration` and :func:`estimate`). The
relations are linear in roughness, so any one length unit used throughout gives the same
numbers in that unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError
from .energy_maps import face_areas

HOUR = 3600.0  # s
MICROMETRE = 1e-6  # m
# an area fraction reached exactly (two faces of equal area, fraction 0.5) must not be lost
# to the rounding of a cumulative sum of areas
_AREA_SLACK = 1e-12


@dataclass(frozen=True)
class Calibration:
    """The coupon's model: Ra0, Ra∞ (m), the reference shear power P_ref (W/m²) and the
    time constant τ_ref (s) at P_ref."""

    initial_ra: float  # m, Ra0
    plateau_ra: float  # m, Ra∞
    reference_power: float  # W/m², P_ref
    time_constant: float  # s, τ_ref


def time_constant(
    initial_ra: float, plateau_ra: float, coupon_ra: float, coupon_time: float
) -> float:
    """τ_ref (in the unit of ``coupon_time``) from a coupon that went from ``initial_ra``
    Ra0 to ``coupon_ra`` Ra_T in ``coupon_time`` T, levelling off at ``plateau_ra`` Ra∞:
    T / ln((Ra0 − Ra∞)/(Ra_T − Ra∞)). Needs Ra0 > Ra_T > Ra∞ ≥ 0 and T > 0 (ValueError)."""
    if not (initial_ra > coupon_ra > plateau_ra >= 0 and coupon_time > 0):
        raise ValueError(
            f"need Ra0 > Ra_T > Ra∞ ≥ 0 and T > 0, got Ra0 = {initial_ra}, "
            f"Ra_T = {coupon_ra}, Ra∞ = {plateau_ra}, T = {coupon_time}"
        )
    return coupon_time / math.log((initial_ra - plateau_ra) / (coupon_ra - plateau_ra))


def _powers(power) -> np.ndarray:
    p = np.asarray(power, dtype=float)
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError("shear powers must be finite and ≥ 0")
    return p


def roughness(time, power, cal: Calibration) -> np.ndarray:
    """Ra (m) after finishing ``time`` (s, ≥ 0) at shear ``power`` (W/m², ≥ 0; arrays
    broadcast): Ra∞ + (Ra0 − Ra∞)·exp(−t·P/(P_ref·τ_ref)). A face at P = 0 keeps Ra0."""
    p = _powers(power)
    t = np.asarray(time, dtype=float)
    if np.any(t < 0):
        raise ValueError("finishing times must be ≥ 0")
    with np.errstate(invalid="ignore"):  # (t = ∞ at P = 0: no finishing, exponent 0)
        exponent = np.where(p > 0, t * p / (cal.reference_power * cal.time_constant), 0.0)
    return cal.plateau_ra + (cal.initial_ra - cal.plateau_ra) * np.exp(-exponent)


def time_to_roughness(target_ra: float, power, cal: Calibration) -> np.ndarray:
    """Time (s) at which a face at shear ``power`` (W/m², ≥ 0) reaches ``target_ra`` (m,
    Ra∞ < target ≤ Ra0): (P_ref·τ_ref/P)·ln((Ra0 − Ra∞)/(target − Ra∞)); ∞ where P = 0
    (0 if the target is Ra0 itself)."""
    if not cal.plateau_ra < target_ra <= cal.initial_ra:
        raise ValueError(
            f"the target Ra ({target_ra}) must lie in (Ra∞, Ra0] = "
            f"({cal.plateau_ra}, {cal.initial_ra}]"
        )
    p = _powers(power)
    log = math.log((cal.initial_ra - cal.plateau_ra) / (target_ra - cal.plateau_ra))
    if log == 0.0:
        return np.zeros_like(p)
    with np.errstate(divide="ignore"):
        return np.where(p > 0, cal.reference_power * cal.time_constant * log / p, math.inf)


def area_reached(face_times, areas, time) -> np.ndarray:
    """Fraction (0–1) of the total area whose faces have reached the target by ``time`` (s;
    a scalar or an array), each face reaching it at ``face_times`` (F,) s (∞: never, not
    even at ``time`` = ∞), weighted by ``areas`` (F,) m²."""
    order = np.argsort(np.asarray(face_times, dtype=float), kind="stable")
    t = np.asarray(face_times, dtype=float)[order]
    cum = np.concatenate([[0.0], np.cumsum(np.asarray(areas, dtype=float)[order])])
    index = np.searchsorted(t, np.asarray(time, dtype=float), side="right")
    reached = cum[np.minimum(index, np.count_nonzero(np.isfinite(t)))]
    return reached / cum[-1]


def area_time(face_times, areas, fraction: float) -> float:
    """The earliest time (s) by which ``fraction`` (0 < f ≤ 1) of the total area has
    reached the target, each face at ``face_times`` (F,) s (∞: never), weighted by
    ``areas`` (F,) m²; ∞ when more than 1 − fraction of the area never does."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction}")
    t = np.asarray(face_times, dtype=float)
    a = np.asarray(areas, dtype=float)
    if t.shape != a.shape or t.ndim != 1 or not a.sum() > 0:
        raise ValueError("need face times and areas of one shape (F,), of non-zero total area")
    order = np.argsort(t, kind="stable")
    cum = np.cumsum(a[order])
    first = int(np.searchsorted(cum, fraction * cum[-1] * (1.0 - _AREA_SLACK), side="left"))
    return float(t[order][min(first, len(t) - 1)])


def shear_power(shear_work, areas, window: float) -> np.ndarray:
    """Shear power per face (W/m²): shear work (F,) J over the window ``window`` (s), per
    face area (F,) m². A face of zero area gets 0 (it counts for no area anywhere)."""
    w, a = np.asarray(shear_work, dtype=float), np.asarray(areas, dtype=float)
    if not window > 0:
        raise ValueError(f"the window must be > 0 s, got {window}")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(a > 0, w / (window * a), 0.0)


def mean_shear_power(shear_work, areas, window: float) -> float:
    """Area-weighted mean shear power over the faces (W/m²): Σ work / (window · Σ area),
    which is Σ Aᵢ·Pᵢ / Σ Aᵢ of :func:`shear_power`."""
    return float(np.sum(shear_work) / (window * np.sum(areas)))


def calibration(settings, reference_power: float) -> Calibration:
    """The :class:`Calibration` of a ``finishing`` config section
    (:class:`vibrobowl.config.Finishing`, µm and hours) at ``reference_power`` P_ref (W/m²:
    the coupon's own, or the reference part's mean in the run)."""
    if not (reference_power > 0 and math.isfinite(reference_power)):
        raise ValueError(f"the reference shear power must be > 0, got {reference_power}")
    ra0 = settings.initial_ra_um * MICROMETRE
    ra_inf = settings.plateau_ra_um * MICROMETRE
    tau = time_constant(
        ra0, ra_inf, settings.coupon.ra_um * MICROMETRE, settings.coupon.hours * HOUR
    )
    return Calibration(ra0, ra_inf, float(reference_power), tau)


@dataclass(frozen=True)
class PartFinish:
    """One part's estimate; per-face arrays (F,) in the order of ``/parts/<k>/faces``."""

    index: int  # k of /parts/<k>
    name: str  # shape or mesh file stem
    areas: np.ndarray  # m²
    power: np.ndarray  # W/m², shear power over the measuring window
    roughness_after: np.ndarray  # m, Ra after finishing.after_hours
    time_to_target: np.ndarray  # s, to reach finishing.target_ra_um (∞: never)
    target_time: float  # s, until area_fraction of the area has reached the target (∞: never)
    reached_after: float  # fraction of the area at the target after finishing.after_hours

    @property
    def mean_power(self) -> float:
        """Area-weighted mean shear power, W/m²."""
        return float(np.sum(self.areas * self.power) / np.sum(self.areas))


@dataclass(frozen=True)
class FinishingEstimate:
    """The estimate of every part of a run."""

    settings: object  # vibrobowl.config.Finishing
    calibration: Calibration
    window: float  # s, the measuring window the shear work was taken over
    parts: tuple[PartFinish, ...]


def estimate(f, settings=None) -> FinishingEstimate | None:
    """The finishing estimate of each part of the open run results file ``f`` (h5py.File,
    :mod:`vibrobowl.results.run`): its faces' shear power from ``/parts/<k>/maps/
    shear_work`` (J) over ``/maps`` attribute ``window_s`` (s), then the model of the
    ``finishing`` section — ``settings`` (:class:`vibrobowl.config.Finishing`) or, when it
    is None, the file's own config. None when neither has one.

    Raises :class:`UserError` naming the file for a file without those maps, a reference
    part it does not hold, or a reference part that the media never slid on.
    """
    name = getattr(f, "filename", "results file")
    if settings is None:
        from ..config import from_mapping, parse_yaml

        data = parse_yaml(f.attrs["config"]) if "config" in f.attrs else None
        if not isinstance(data, dict) or data.get("finishing") is None:
            return None
        settings = from_mapping(data, source=f"{name} (its config)").finishing
    keys = sorted(f["parts"], key=int) if "parts" in f else []
    window = float(f["maps"].attrs.get("window_s", math.nan)) if "maps" in f else math.nan
    if not (window > 0 and math.isfinite(window)):
        raise UserError(
            f"'{name}': no /maps attribute window_s (the measuring window, s), so no shear "
            "power: the file was written before the per-face maps by mechanism; rerun the "
            "scenario with this version"
        )
    faces = {int(k): _part_faces(f, k, name) for k in keys}
    coupon = settings.coupon
    if coupon.shear_power_W_m2 is not None:
        reference = coupon.shear_power_W_m2
    else:
        k = coupon.reference_part
        if k not in faces:
            raise UserError(
                f"'{name}': finishing.coupon.reference_part = {k}: the file holds "
                f"{len(faces)} parts (0 to {len(faces) - 1})"
            )
        areas, work = faces[k]
        reference = mean_shear_power(work, areas, window)
        if not reference > 0:
            raise UserError(
                f"'{name}': finishing.coupon.reference_part = {k}: part {k} did no shear "
                "work in the measuring window, so it cannot be the reference; give "
                "finishing.coupon.shear_power_W_m2 instead"
            )
    cal = calibration(settings, reference)
    after = settings.after_hours * HOUR
    target = settings.target_ra_um * MICROMETRE
    parts = []
    for k, (areas, work) in faces.items():
        power = shear_power(work, areas, window)
        times = time_to_roughness(target, power, cal)
        parts.append(
            PartFinish(
                index=k,
                name=str(f[f"parts/{k}"].attrs.get("name", f"part {k}")),
                areas=areas,
                power=power,
                roughness_after=roughness(after, power, cal),
                time_to_target=times,
                target_time=area_time(times, areas, settings.area_fraction),
                reached_after=float(area_reached(times, areas, after)),
            )
        )
    return FinishingEstimate(settings, cal, window, tuple(parts))


def _part_faces(f, k: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(face areas (F,) m², shear work (F,) J) of ``/parts/<k>``, checked."""
    g = f[f"parts/{k}"]
    path = f"/parts/{k}/maps/shear_work"
    if path.lstrip("/") not in f:
        raise UserError(
            f"'{name}': no {path} (J per face): the file was written before the per-face "
            "maps by mechanism; rerun the scenario with this version"
        )
    areas = face_areas(g["vertices"][()], g["faces"][()])
    work = np.asarray(f[path][()], dtype=float)
    if work.shape != areas.shape:
        raise UserError(f"'{name}': {path} has shape {work.shape}, for {len(areas)} faces")
    if not np.all(np.isfinite(work)) or np.any(work < 0):
        raise UserError(f"'{name}': {path} holds values that are negative or not finite")
    return areas, work
