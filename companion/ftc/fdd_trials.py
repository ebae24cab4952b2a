"""FDD trials on random fault draws: detection, isolation and identification times and the false-alarm rate.

A trial flies the nominal PID (:class:`companion.ftc.gs_pid.GsPid`, unscheduled, so the FDD only watches) on the
1 m square of §4.1 with the FDD of :mod:`companion.ftc.fdd` at the companion's 50 Hz, and a fault drawn by
:func:`draw_fault`: one rotor loses 10-50 % (eq. 65) or all rotors lose 10-40 % (§4.1/4.2's total loss), at a time
drawn in [4, 6] s. What is measured against the truth:

* detection delay (detection time − onset), isolation correct (isolated set == faulty rotors),
* identification delay and error max_i |α̂_i − α_i| at identification,
* a false alarm: a detection before the onset, or any detection in a fault-free flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.ftc.fdd import FddConfig
from companion.ftc.ftc_flight import FlightSetup, fly
from companion.ftc.gs_pid import GsPid
from companion.ftc.qball_model import QballParams
from companion.ftc.references import Square


@dataclass(frozen=True, slots=True)
class FaultDraw:
    """The α after the fault and its onset."""

    alpha: tuple[float, float, float, float]
    onset_s: float

    @property
    def faulty(self) -> tuple[int, ...]:
        """Rotors (0-based, the chapter's order) with α < 1."""
        return tuple(i for i, a in enumerate(self.alpha) if a < 1.0)


@dataclass(frozen=True, slots=True)
class FddTrial:
    """One trial's measured figures (NaN: did not happen)."""

    draw: FaultDraw | None
    detection_delay_s: float
    isolation_correct: bool
    identification_delay_s: float
    identification_error: float
    false_alarm: bool


def draw_fault(rng: np.random.Generator) -> FaultDraw:
    """A single-rotor loss of 10-50 % (3 in 4 draws) or a loss of 10-40 % of all rotors; onset in [4, 6] s."""
    alpha = np.ones(4)
    if rng.random() < 0.75:
        alpha[int(rng.integers(4))] = 1.0 - rng.uniform(0.1, 0.5)
    else:
        alpha[:] = 1.0 - rng.uniform(0.1, 0.4)
    a = tuple(float(round(v, 3)) for v in alpha)
    return FaultDraw((a[0], a[1], a[2], a[3]), float(rng.uniform(4.0, 6.0)))


def run_trial(
    params: QballParams, draw: FaultDraw | None, seed: int, *, duration_s: float = 8.0, config: FddConfig | None = None
) -> FddTrial:
    """Fly one trial (``draw`` None: fault-free for ``duration_s``)."""
    onset = draw.onset_s if draw is not None else math.inf
    alpha = draw.alpha if draw is not None else (1.0, 1.0, 1.0, 1.0)
    end = max(duration_s, onset + 3.0) if draw is not None else duration_s
    setup = FlightSetup(end, onset, alpha, fdd=config or FddConfig())
    rec = fly(params, GsPid(params, scheduled=False), Square(1.0, 4.0, 1.0, 1.0), setup, seed)
    rep = rec.fdd
    detected = rep.detected_s if rep.detected_s is not None else math.nan
    false_alarm = rep.detected_s is not None and (draw is None or rep.detected_s < onset)
    if draw is None:
        return FddTrial(None, math.nan, False, math.nan, math.nan, false_alarm)
    ident = rep.identified_s if rep.identified_s is not None else math.nan
    err = (
        float(np.max(np.abs(rep.alpha_at_identification - np.asarray(alpha))))
        if rep.alpha_at_identification is not None
        else math.nan
    )
    return FddTrial(draw, detected - onset, rep.isolated == draw.faulty, ident - onset, err, false_alarm)


__all__ = ["FaultDraw", "FddTrial", "draw_fault", "run_trial"]
