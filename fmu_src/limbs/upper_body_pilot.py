"""Whole-upper-body pilot as linear-model data (signals of the pilot models), for a subject.

:func:`linear_model_fields` returns the keyword arguments of
``couplings.analysis.linear.LinearModel`` (fmu_src never imports couplings): the assembled torso +
seat + both arms (:mod:`.whole_body`), reduced by modal truncation with static correction
(modes up to ``band_hz`` kept exactly, exact at 0 Hz).

Signals (SI, README sign conventions)
    inputs  ``floor_accel_z`` (m/s2, up, about 1 g), ``control_torque`` (N.m, raising the
            collective), ``cyclic_long_torque`` (N.m, on the cyclic, positive = stick angle up/aft)
    outputs ``collective_angle`` (rad, absolute), ``collective_delta`` (rad), ``collective_rate``
            (rad/s), ``grip_force`` (N), ``pivot_torque`` (N.m: torque of the hand on the collective
            lever, 0 at trim), ``cyclic_long_angle`` (rad, absolute), ``cyclic_long_delta`` (rad)
The floor fore-aft acceleration is not an input: the torso model has only the vertical excitation.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from ..body import REFERENCE
from ..body.descriptor import EquilibriumError
from ..body import Subject as BodySubject
from .arm import JointImpedance
from .upper_body import UPPER_BODY_IMPEDANCE, arms_for, torso_for
from .whole_body import UpperBodyOptions, assemble, modal_reduce, torso_part

__all__ = ["PilotSettings", "INPUTS", "OUTPUTS", "OUTPUT_UNITS", "linear_model_fields", "close_lever_damper"]

INPUTS = ("floor_accel_z", "control_torque", "cyclic_long_torque")
INPUT_UNITS = ("m/s2", "N.m", "N.m")
OUTPUTS = ("collective_angle", "collective_delta", "collective_rate", "grip_force", "pivot_torque",
           "cyclic_long_angle", "cyclic_long_delta")
OUTPUT_UNITS = ("rad", "rad", "rad/s", "N", "N.m", "rad", "rad")


@dataclasses.dataclass(frozen=True)
class PilotSettings:
    """Configuration of the upper-body pilot (defaults: the calibrated reference configuration).

    collective_setting : fraction of the collective travel (0.5 = H_BDFT_1's case).
    joints : arm joint impedance (both arms; default the H_BDFT_1 calibration).
    options : seat, backrest and ROM band.
    """

    collective_setting: float = 0.5
    joints: JointImpedance = UPPER_BODY_IMPEDANCE
    options: UpperBodyOptions = UpperBodyOptions()

    def __post_init__(self):
        if not (isinstance(self.collective_setting, (int, float)) and 0.0 <= self.collective_setting <= 1.0):
            raise ValueError(f"collective_setting must be in [0, 1] (fraction of travel), got {self.collective_setting!r}")


def linear_model_fields(subject: BodySubject = REFERENCE, settings: Optional[PilotSettings] = None,
                        torso=None, fast="compiled", deflection=None, warm=None) -> dict:
    """``LinearModel`` keyword arguments of the upper-body pilot of ``subject`` (see module docstring).

    ``torso``: a precomputed :class:`~fmu_src.limbs.whole_body.TorsoPart` for this subject and
    setting (default: :func:`~fmu_src.limbs.upper_body.torso_for`, cached).  ``fast``: how a new
    subject's torso is linearised (:func:`~fmu_src.limbs.whole_body.torso_part`; default the
    compiled measures, ``True`` the element-by-element path of 0.2).  ``deflection``: Newton start
    as a deflection from the reference pose (default the reference subject's; a population passes
    its previous, neighbouring subject's).  ``warm``: a :class:`fmu_src.body.compiled.WarmStart`
    carried from subject to subject (its deflection and Newton matrix; updated here).
    """
    st = settings or PilotSettings()
    arms = arms_for(subject, st.joints, st.collective_setting, posture=st.options.posture)
    lins = {s: a.linear_matrices() for s, a in arms.items()}
    if torso is None:
        # Not cached per subject (a population has new subjects); the Newton start is the cached
        # reference subject's equilibrium deflection.
        ref = torso_for(REFERENCE, st.collective_setting, st.options)
        loads = {s: m.shoulder_load for s, m in lins.items()}
        warm = warm if fast == "compiled" else None
        warmed = warm is not None and (warm.deflection is not None or warm.lu is not None)
        start = deflection
        if start is None:
            start = warm.deflection if warm is not None and warm.deflection is not None else ref.deflection
        if subject == REFERENCE:
            torso = ref
        else:
            try:
                torso = torso_part(subject, loads, st.options, deflection=start, fast=fast, warm=warm)
            except EquilibriumError:
                if not warmed:
                    raise
                # A neighbour's start can lead the damped Newton astray on the cushion law: the cold
                # start (the reference subject's deflection, fresh Jacobian), as without a warm start.
                warm.__init__()
                torso = torso_part(subject, loads, st.options,
                                   deflection=ref.deflection if deflection is None else deflection, fast=fast,
                                   warm=warm)
    wb = assemble(torso, arms, lins)
    A, B = wb.first_order()
    n = wb.M.shape[0]
    z = np.zeros(n)
    lv_c, lv_y = arms["left"].lever, arms["right"].lever
    th = np.concatenate((wb.out["collective_delta"], z))
    thd = np.concatenate((z, wb.out["collective_delta"]))
    # Collective lever free body (linear part, as fmu_src.limbs.bdft.linear_model_fields):
    # torque of the hand on the lever = I_A th'' + c_A th' + (k_A - g m eta S sin th0) th + m eta S cos th0 a_z.
    k_lever = lv_c.k_A - 9.80665 * lv_c.m_S * lv_c.eta_S * lv_c.S * math.sin(lv_c.theta_eq)
    f_lever = lv_c.m_S * lv_c.eta_S * lv_c.S * math.cos(lv_c.theta_eq)
    thdd_c, thdd_d = thd @ A, thd @ B
    piv_c = lv_c.pivot_inertia * thdd_c + lv_c.c_A * thd + k_lever * th
    piv_d = lv_c.pivot_inertia * thdd_d + np.array([f_lever, -1.0, 0.0])
    cyc = np.concatenate((wb.out["cyclic_long_delta"], z))
    C = np.vstack((th, th, thd, piv_c / lv_c.S, piv_c, cyc, cyc))
    D = np.zeros((7, 3))
    D[3], D[4] = piv_d / lv_c.S, piv_d
    # Dominance on the lever channels: collective and cyclic per floor acceleration, collective
    # per its control torque.
    Ar, Br, Cr, Dr = modal_reduce(A, B, C, D, st.options.band_hz, st.options.min_dominance,
                                  channels=((1, 0), (6, 0), (1, 1)))
    nx = Ar.shape[0]
    return dict(A=Ar, B=Br, C=Cr, D=Dr, states=tuple(f"mode{i}" for i in range(nx)), inputs=INPUTS,
                outputs=OUTPUTS, state_units=("1",) * nx, input_units=INPUT_UNITS, output_units=OUTPUT_UNITS,
                x0=np.zeros(nx), u0=np.zeros(3),
                y0=np.array([lv_c.theta_eq, 0.0, 0.0, 0.0, 0.0, lv_y.theta_eq, 0.0]),
                operating_point={"model": "upper-body", "subject": subject.to_dict(),
                                 "collective_setting": st.collective_setting, "seat": st.options.seat,
                                 "backrest": st.options.backrest, "band_hz": st.options.band_hz,
                                 "recline_deg": st.options.posture.recline_deg,
                                 "trim.theta": lv_c.theta_eq, "trim.cyclic_long": lv_y.theta_eq})


def close_lever_damper(A, B, C, D, inputs, outputs, added_damping: float):
    """(A, B, C, D) with ``control_torque = -added_damping * collective_rate`` closed (N.m.s/rad).

    Static output feedback ``u_t = k (C_r x + D_r u)``, ``k = -c / (1 + c D_r,t)`` (the rate's own
    direct feedthrough from the torque included); the ``control_torque`` input remains an external
    torque added to the damper's.  This is an added viscous damper at the collective pivot (``c_A + c``).
    """
    A, B, C, D = (np.array(m, dtype=float) for m in (A, B, C, D))
    c = float(added_damping)
    if not (math.isfinite(c) and c >= 0.0):
        raise ValueError(f"added lever damping must be >= 0 N.m.s/rad, got {added_damping!r}")
    if c == 0.0:
        return A, B, C, D
    it, ir = list(inputs).index("control_torque"), list(outputs).index("collective_rate")
    denom = 1.0 + c * D[ir, it]
    if abs(denom) < 1e-12:
        raise ValueError("added damping makes the lever-rate feedback singular (1 + c D = 0)")
    k = -c / denom
    kx, ku = k * C[ir], k * D[ir].copy()
    ku[it] = 1.0 / denom  # the external torque's share that remains
    e = np.eye(B.shape[1])[it]
    bt, dt = B[:, it:it + 1], D[:, it:it + 1]
    return (A + bt @ kx[None], B + bt @ (ku - e)[None], C + dt @ kx[None], D + dt @ (ku - e)[None])


def fmu_rom_data(subject: BodySubject = REFERENCE, settings: Optional[PilotSettings] = None,
                 added_lever_damping: float = 0.0) -> dict:
    """JSON-ready ROM of the upper-body pilot for the pilot FMU (``fmu_src.pilot.rom_engine``), with
    ``added_lever_damping`` (N.m.s/rad) on the collective (:func:`close_lever_damper`)."""
    d = linear_model_fields(subject, settings, fast=True)  # the FMU's ROM: the 0.2 path, bit for bit
    d["A"], d["B"], d["C"], d["D"] = close_lever_damper(d["A"], d["B"], d["C"], d["D"], d["inputs"], d["outputs"],
                                                        added_lever_damping)
    return {"added_lever_damping": float(added_lever_damping), "model": "upper-body", "subject": subject.to_dict(),
            "inputs": list(d["inputs"]),
            "outputs": list(d["outputs"]), "A": d["A"].tolist(), "B": d["B"].tolist(), "C": d["C"].tolist(),
            "D": d["D"].tolist(), "y0": d["y0"].tolist(),
            "operating_point": {k: v for k, v in d["operating_point"].items() if k != "subject"}}
