"""Whole-upper-body BDFT: one calibration (H_BDFT_1, whole body), then predictions (issue 16).

Calibrated: the arm impedance only (common joint stiffness scale, tau, grip stiffness), on ONE
reference, H_BDFT_1 (Aresi et al. eq. 52; collective 50 %): peak frequency, dominant-pole damping
and absolute peak level.  The body, seat and backrest values are those of :mod:`fmu_src.body.params`
(all assumed there, chosen once, not retuned here).  Predicted with nothing retuned: H_BDFT_3
(collective 10 %: the lever trim/geometry changes, the body does not), Table 3's upper-limb-only
rows (arm on a seat-fixed shoulder) and the longitudinal cyclic (right arm, same impedance).

``python -m fmu_src.limbs.upper_body`` prints every figure of docs/upper_body_pilot.md.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
import sys
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from ..body import REFERENCE
from ..body import Subject as BodySubject
from ..body.nonlinear import one_blas_thread
from ..body.params import SEAT_RANGES
from ..body.posture import Posture
from ..body.tables import TABLE2_SUBJECTS
from ..params import ParameterError
from .anthropometry import arm_segments
from .arm import BASELINE_IMPEDANCE, ArmLeverModel, JointImpedance
from .bdft import F_BAND, arm_only, transfer_function_summary
from .inceptors import collective, cyclic_longitudinal
from .presets import ARM_ONLY_COLLECTIVE, TABLE3
from .seat_placement import DESIGN_SETTING, SEAT_ADJUSTMENT, SeatAdjustment, placed_levers
from .whole_body import TorsoPart, UpperBodyOptions, WholeBody, assemble, limb_subject, torso_part

__all__ = ["Summary", "fast_summary", "UPPER_BODY_IMPEDANCE", "CALIBRATION_TARGET", "arms_for", "torso_for",
           "whole_body", "calibrate_whole_body", "predictions", "table2_subjects"]

#: H_BDFT_1 (seed fit, collective 50 %): peak Hz, dominant-pole damping, peak dB re 1 rad/(m/s2).
CALIBRATION_TARGET = (1.7690, 0.3420, -30.66)

#: Calibration tolerances of issue 16: relative peak frequency, dominant-pole damping, level (dB).
TOLERANCES = (0.03, 0.03, 1.0)

#: Result of :func:`calibrate_whole_body` (issue 25: reference subject, IK posture with 10 deg recline,
#: suspended seat + unilateral backrest, 50 %; free: stiffness scale, tau, k_grip and the seat K_s within
#: its sourced range): stiffness scale 3.42221 x BASELINE_IMPEDANCE (k_shoulder 51.3, k_elbow 34.2,
#: k_wrist 8.56 N.m/rad), tau 0.060255 s, k_grip 262.568 N.m/rad (c_grip kept), K_s 53 774 N/m
#: (``SeatParams.k_s``).  All three H_BDFT_1 targets reached (84 evaluations, 52 s): peak 1.769 Hz,
#: dominant-pole zeta 0.342, level -30.66 dB (residuals < 1e-8).  tests/test_upper_body_pilot.py
#: re-evaluates the residual.
UPPER_BODY_IMPEDANCE = BASELINE_IMPEDANCE.scaled(3.4222138, tau=0.06025491).replace(k_grip=262.56772)


@dataclasses.dataclass(frozen=True)
class Summary:
    """BDFT figures: peak (Hz, dB re 1 rad/(m/s2)), static gain, dominant pole (Hz, zeta), poles."""

    peak_hz: float
    peak_db: float
    static_gain: float
    dominant: Tuple[float, float]
    poles: Tuple[Tuple[float, float], ...]
    eq23_peak_db: float

    def to_dict(self) -> dict:
        return {"peak_hz": self.peak_hz, "peak_db": self.peak_db, "static_gain": self.static_gain,
                "dominant_hz": self.dominant[0], "dominant_zeta": self.dominant[1], "eq23_peak_db": self.eq23_peak_db,
                "poles_below_10hz": [list(p) for p in self.poles if p[0] < 10.0 and p[1] < 0.99]}


def fast_summary(A: np.ndarray, b: np.ndarray, c: np.ndarray, theta0: float, band=F_BAND) -> Summary:
    """Peak, static gain and dominant mode of ``c (sI - A)^-1 b`` from ONE eigendecomposition.

    Same definitions as :func:`fmu_src.limbs.bdft.summarize` (dominant = oscillatory mode with the
    largest ``|c v_k w_k b| / |s_k|``; peak by grid + golden section), evaluated on the modal sum.
    """
    lam, V = np.linalg.eig(A)
    r = (c @ V) * np.linalg.solve(V, b)

    def resp(f):
        s = 2j * np.pi * np.atleast_1d(f)
        return (r[None, :] / (s[:, None] - lam[None, :])).sum(axis=1)

    f = np.geomspace(band[0], band[1], 400)
    mag = np.abs(resp(f))
    k = int(np.argmax(mag))
    if 0 < k < len(f) - 1:
        a, bb = f[k - 1], f[k + 1]
        gr = (math.sqrt(5) - 1) / 2
        for _ in range(50):
            x1, x2 = bb - gr * (bb - a), a + gr * (bb - a)
            if abs(resp(x1)[0]) > abs(resp(x2)[0]):
                bb = x2
            else:
                a = x1
        fp = 0.5 * (a + bb)
    else:
        fp = f[k]
    mp = float(abs(resp(fp)[0]))
    osc = [(abs(r[k]) / abs(lk), k) for k, lk in enumerate(lam) if lk.imag > 1e-9]
    kd = max(osc)[1] if osc else None
    dom = (abs(lam[kd]) / (2 * math.pi), -lam[kd].real / abs(lam[kd])) if kd is not None else (math.nan, math.nan)
    poles = tuple(sorted((abs(lk) / (2 * math.pi), -lk.real / abs(lk)) for lk in lam if lk.imag > 1e-9))
    return Summary(peak_hz=float(fp), peak_db=20 * math.log10(mp), static_gain=float((-(r / lam).sum()).real),
                   dominant=dom, poles=poles, eq23_peak_db=20 * math.log10(mp / abs(theta0)))


def arms_for(subject: BodySubject = REFERENCE, joints: JointImpedance = None, setting: float = 0.5,
             cyclic_joints: Optional[JointImpedance] = None, posture: Posture = Posture(),
             adjustment: SeatAdjustment = SEAT_ADJUSTMENT) -> Dict[str, ArmLeverModel]:
    """Left arm on the collective at ``setting``, right arm on the longitudinal cyclic, with the seat
    placed for ``subject`` within ``adjustment`` (:mod:`.seat_placement`; the reference subject sits
    at the design point)."""
    joints = joints or UPPER_BODY_IMPEDANCE
    ls = limb_subject(subject)
    levers = {"left": collective(setting), "right": cyclic_longitudinal()}
    if subject != REFERENCE:
        design = {"left": collective(DESIGN_SETTING), "right": cyclic_longitudinal()}
        levers, _ = placed_levers(subject, levers, design, posture, adjustment)
    return {"left": ArmLeverModel(segments=arm_segments(ls, "left"), lever=levers["left"], joints=joints),
            "right": ArmLeverModel(segments=arm_segments(ls, "right"), lever=levers["right"],
                                   joints=cyclic_joints or joints)}


@functools.lru_cache(maxsize=64)
def torso_for(subject: BodySubject = REFERENCE, setting: float = 0.5,
              options: UpperBodyOptions = UpperBodyOptions()) -> TorsoPart:
    """Cached torso part under the arms' static loads (the loads do not depend on the impedance:
    the trim rests make the grip force zero, so the shoulder carries the arm weight and moment)."""
    arms = arms_for(subject, BASE_FOR_LOADS, setting, posture=options.posture)
    start = None if subject == REFERENCE else torso_for(REFERENCE, setting, options).deflection
    # One BLAS thread: OpenBLAS's threaded kernels round differently (1e-16 here), and the cached
    # reference equilibrium is the Newton start of every population member, so a population's
    # results must not depend on whether the cache was filled in a one-thread worker or in a
    # threaded process (a resumed run is byte-identical to an uninterrupted one, tested).
    with one_blas_thread():
        return torso_part(subject, {s: a.linear_matrices().shoulder_load for s, a in arms.items()}, options,
                          deflection=start, fast="compiled")


#: Any admissible impedance gives the same shoulder loads (used only for them).
BASE_FOR_LOADS = ARM_ONLY_COLLECTIVE


def whole_body(subject: BodySubject = REFERENCE, joints: JointImpedance = None, setting: float = 0.5,
               options: UpperBodyOptions = UpperBodyOptions()) -> WholeBody:
    """Assembled whole upper body (both arms) for ``subject``."""
    return assemble(torso_for(subject, setting, options), arms_for(subject, joints, setting, posture=options.posture))


def _summ_wb(wb: WholeBody, output: str, theta0: float) -> Summary:
    A, B = wb.first_order()
    n = wb.M.shape[0]
    c = np.concatenate((wb.out[output], np.zeros(n)))
    return fast_summary(A, B[:, 0], c, theta0)


def _summ_arm(arm: ArmLeverModel) -> Summary:
    ss = arm_only(arm)
    return fast_summary(ss.A, ss.B[:, 0], ss.C[0], arm.lever.theta_eq)


def summaries(subject: BodySubject = REFERENCE, joints: JointImpedance = None, setting: float = 0.5,
              options: UpperBodyOptions = UpperBodyOptions()) -> Dict[str, Summary]:
    """Whole-body and upper-limbs-only summaries, collective and longitudinal cyclic."""
    arms = arms_for(subject, joints, setting, posture=options.posture)
    wb = assemble(torso_for(subject, setting, options), arms)
    return {"collective_whole_body": _summ_wb(wb, "collective_delta", arms["left"].lever.theta_eq),
            "cyclic_whole_body": _summ_wb(wb, "cyclic_long_delta", arms["right"].lever.theta_eq),
            "collective_upper_limb": _summ_arm(arms["left"]),
            "cyclic_upper_limb": _summ_arm(arms["right"])}


def _impedance(z: Sequence[float]) -> JointImpedance:
    return BASELINE_IMPEDANCE.scaled(math.exp(z[0]), tau=math.exp(z[1])).replace(k_grip=math.exp(z[2]))


def calibration_residual(joints: JointImpedance, target=CALIBRATION_TARGET,
                         options: UpperBodyOptions = UpperBodyOptions()) -> np.ndarray:
    """Errors of the whole-body collective BDFT at 50 % against H_BDFT_1, each divided by its
    tolerance (3 % peak frequency, 0.03 dominant damping, 1 dB level): |r_i| <= 1 is on target."""
    s = _summ_wb(whole_body(joints=joints, options=options), "collective_delta", collective(0.5).theta_eq)
    return np.array([math.log(s.peak_hz / target[0]) / TOLERANCES[0], (s.dominant[1] - target[1]) / TOLERANCES[1],
                     (s.peak_db - target[2]) / TOLERANCES[2]])


#: Free seat value of the calibration and its sourced range (docs/upper_body_parameters.md section 5):
#: suspension stiffness K_s (N/m) for a seat + occupant suspension mode of 2-5 Hz.
K_S_RANGE = SEAT_RANGES["k_s"]


def calibrate_whole_body(x0: Tuple[float, ...] = (3.32, 0.070, 42.0, 3.0e4),
                         progress: Optional[Callable[[int], None]] = None,
                         options: UpperBodyOptions = UpperBodyOptions()) -> Tuple[JointImpedance, dict]:
    """Least-squares fit of (stiffness scale, tau, k_grip, K_s) to H_BDFT_1 on the whole body.

    Free: the arm joint impedance (common stiffness scale x BASELINE_IMPEDANCE, tau = c/k, grip
    stiffness) and the seat suspension stiffness K_s within :data:`K_S_RANGE`; everything else is
    sourced or a stated posture assumption.  Returns the impedance and ``info`` (values, residuals,
    reached flag, evaluations).  Bounds: scale 0.05..100, tau 1 ms..1 s, k_grip 0.5..2e4 N.m/rad.
    Reproduce with ``python -m fmu_src.limbs.upper_body --calibrate`` (a few minutes: each K_s
    needs a new torso equilibrium).
    """
    from scipy.optimize import least_squares

    count = [0]

    def opts(z):
        return dataclasses.replace(options, seat_params=options.seat_params.replace(k_s=math.exp(z[3])))

    def resid(z):
        count[0] += 1
        if progress:
            progress(count[0])
        try:
            r = calibration_residual(_impedance(z), options=opts(z))
        except (ParameterError, ValueError):
            return np.full(3, 10.0)
        return r if np.all(np.isfinite(r)) else np.full(3, 10.0)

    lo = np.log([0.05, 1e-3, 0.5, K_S_RANGE[0]])
    hi = np.log([100.0, 1.0, 2e4, K_S_RANGE[1]])
    sol = least_squares(resid, np.log(x0), bounds=(lo, hi), xtol=1e-10, ftol=1e-10, gtol=1e-10, diff_step=1e-4)
    imp = _impedance(sol.x)
    r = calibration_residual(imp, options=opts(sol.x))
    info = {"stiffness_scale": math.exp(sol.x[0]), "tau": math.exp(sol.x[1]), "k_grip": math.exp(sol.x[2]),
            "k_s": math.exp(sol.x[3]),
            "residual": {"peak_rel": math.expm1(r[0] * TOLERANCES[0]), "zeta": float(r[1] * TOLERANCES[1]),
                         "peak_db": float(r[2] * TOLERANCES[2])},
            "reached": bool(np.all(np.abs(r) <= 1.0)),
            "evaluations": count[0]}
    return imp, info


def seed_summaries() -> dict:
    """H_BDFT_1 and H_BDFT_3 figures recomputed from the printed coefficients."""
    from ..pilot.seed_data import H_BDFT_1, H_BDFT_3
    return {"H_BDFT_1": transfer_function_summary(*H_BDFT_1), "H_BDFT_3": transfer_function_summary(*H_BDFT_3)}


def predictions(joints: JointImpedance = None, options: UpperBodyOptions = UpperBodyOptions()) -> dict:
    """Calibration case and predictions (nothing retuned) with the seed numbers side by side."""
    joints = joints or UPPER_BODY_IMPEDANCE
    s50 = summaries(REFERENCE, joints, 0.5, options)
    s10 = summaries(REFERENCE, joints, 0.1, options)
    out = {"50pct": {k: v.to_dict() for k, v in s50.items()},
           "10pct": {k: v.to_dict() for k, v in s10.items()},
           "seed": seed_summaries(), "table3": TABLE3}
    for inc, key in (("collective", "collective"), ("cyclic", "cyclic_longitudinal")):
        wb, ul = s50[f"{inc}_whole_body"], s50[f"{inc}_upper_limb"]
        t = TABLE3[key]
        out[f"{inc}_db_change"] = {"model": wb.eq23_peak_db - ul.eq23_peak_db,
                                   "table3": t["whole_body"][1] - t["upper_limb"][1]}
    return out


def table2_subjects() -> Dict[str, BodySubject]:
    """The three Zanoni Table 2 subjects as body-model subjects."""
    out = {}
    for k, row in enumerate(TABLE2_SUBJECTS, 1):
        d = row if isinstance(row, dict) else dataclasses.asdict(row)
        out[f"table2_{k}"] = BodySubject(age=d.get("age", 34.0), gender=d.get("gender", "male"),
                                         stature=d["stature"], mass=d["mass"])
    return out


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m fmu_src.limbs.upper_body", description=__doc__.splitlines()[0])
    ap.add_argument("--calibrate", action="store_true",
                    help="re-run the H_BDFT_1 calibration (arm impedance + K_s; about a minute)")
    a = ap.parse_args(argv)
    res = {}
    joints = None
    if a.calibrate:
        joints, info = calibrate_whole_body()
        res["calibration"] = info
    res["predictions"] = predictions(joints)
    json.dump(res, sys.stdout, indent=1, default=float)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
