"""Plausibility checks of a prepared trial: numbers that no human throw has, caught before they are analysed.

A file in millimetres read as metres, a mapping whose ``up`` axis is not the lab's vertical, a body mass in
pounds: each gives results that look like numbers. :func:`check_prepared` refuses such a trial with a
``ValueError`` that names the file, what it found, the limit, and the ``[checks]`` key of the configuration
that sets it (:mod:`jaxthrow.config`), so that an unusual but real subject can be let through. All checks
run; the message lists every one that failed. NumPy only, on :class:`jaxthrow.pipeline.Prepared`'s arrays:

- body mass and height (where the trial's metadata has it) within human ranges;
- median segment lengths over the window, from the virtual markers: trunk T-LOW -> T-UP, upper arm SHO -> ELB,
  forearm ELB -> wrist centre (mid WR-R, WR-U), hand wrist centre -> MP;
- the thorax upright in the model frame: the median angle of T-LOW -> T-UP from +Z (a wrong ``meta.up``);
- the peak speed of MP below a physical bound.
"""

from __future__ import annotations

import numpy as np

from ..throwing.models import HIRASHIMA_MARKERS
from .config import Config

UNITS_HINT = "are the units right (the mapping's meta.units, markers.units or --units)?"


def segment_lengths(markers: np.ndarray) -> dict[str, float]:
    """Median lengths (m) of the trunk, upper arm, forearm and hand from the virtual markers ``(T, >= 7, 3)``
    (order of :data:`jaxthrow.models.HIRASHIMA_MARKERS`), keyed by their ``[checks]`` key."""
    x = dict(zip(HIRASHIMA_MARKERS, np.moveaxis(np.asarray(markers)[:, :7], 1, 0)))
    wrist = 0.5 * (x["WR-R"] + x["WR-U"])

    def median(a, b):
        return float(np.median(np.linalg.norm(a - b, axis=-1)))

    return {
        "trunk_length_m": median(x["T-UP"], x["T-LOW"]),
        "upper_arm_length_m": median(x["ELB"], x["SHO"]),
        "forearm_length_m": median(wrist, x["ELB"]),
        "hand_length_m": median(x["MP"], wrist),
    }


def trunk_tilt_deg(markers: np.ndarray) -> float:
    """The median angle (deg) of T-LOW -> T-UP from the model's vertical +Z over the frames of ``markers``."""
    d = np.asarray(markers)[:, 1] - np.asarray(markers)[:, 0]
    cos = d[:, 2] / np.linalg.norm(d, axis=1)
    return float(np.degrees(np.median(np.arccos(np.clip(cos, -1.0, 1.0)))))


def hand_speed_peak(markers: np.ndarray, rate: float) -> float:
    """The peak speed (m/s) of MP (``markers[:, 6]``) by central differences at ``rate`` Hz."""
    v = np.gradient(np.asarray(markers)[:, 6], 1.0 / rate, axis=0)
    return float(np.max(np.linalg.norm(v, axis=1)))


_NAMES = {
    "trunk_length_m": "trunk T-LOW -> T-UP",
    "upper_arm_length_m": "upper arm SHO -> ELB",
    "forearm_length_m": "forearm ELB -> wrist centre",
    "hand_length_m": "hand wrist centre -> MP",
}


def problems(prepared, config: Config | None = None) -> list[str]:
    """Every failed check of a :class:`jaxthrow.pipeline.Prepared` trial, one sentence each (empty: none);
    ``config``'s ``[checks]`` limits (default: :class:`Config`'s)."""
    config = Config() if config is None else config
    out = []

    def outside(what: str, value: float, key: str, bounds, unit: str, hint: str):
        lo, hi = bounds
        if not lo <= value <= hi:
            out.append(
                f"{what} {value:.4g} {unit} is outside checks.{key} = [{lo:g}, {hi:g}]: {hint}; to accept it, "
                f"set checks.{key} in the configuration"
            )

    outside(
        "body mass",
        prepared.body_mass_kg,
        "body_mass_kg",
        config.check_body_mass_kg,
        "kg",
        "is it in kg (subject.body_mass_kg, --body-mass or the metadata)?",
    )
    height = getattr(prepared.trial, "height", None)
    if height is not None:
        outside(
            "height", float(height), "height_m", config.check_height_m, "m", "is it in metres (the metadata)?"
        )
    for key, length in segment_lengths(prepared.markers).items():
        outside(
            f"{_NAMES[key]} (median)",
            length,
            key,
            getattr(config, key),
            "m",
            UNITS_HINT + " Does the mapping give the right markers?",
        )
    tilt = trunk_tilt_deg(prepared.markers)
    if not tilt <= config.trunk_tilt_max_deg:
        out.append(
            f"the thorax (T-LOW -> T-UP) leans {tilt:.0f} deg from the model's vertical (median over the window), "
            f"more than checks.trunk_tilt_max_deg = {config.trunk_tilt_max_deg:g}: is the mapping's meta.up the "
            "lab's vertical axis? To accept it, set checks.trunk_tilt_max_deg in the configuration"
        )
    speed = hand_speed_peak(prepared.markers, config.rate_hz)
    if not speed <= config.hand_speed_max_m_s:
        out.append(
            f"the hand (MP) peaks at {speed:.4g} m/s, more than checks.hand_speed_max_m_s = "
            f"{config.hand_speed_max_m_s:g}: {UNITS_HINT} To accept it, set checks.hand_speed_max_m_s in the "
            "configuration"
        )
    return out


def check_prepared(prepared, config: Config | None = None):
    """``prepared`` if it passes every check (module docstring), else ``ValueError`` naming its file and what
    failed."""
    found = problems(prepared, config)
    if found:
        raise ValueError(f"{prepared.trial.path}: implausible trial: " + "; ".join(found))
    return prepared
