r"""Whole upper body: the seated torso/seat model (:mod:`fmu_src.body`) with both arm + inceptor
substructures (:mod:`fmu_src.limbs.arm`) attached at the shoulders (issue 16).

Assembly (docs/upper_body_pilot.md §1)
--------------------------------------
* Torso: ``torso_builder(subject, BodyOptions(seat, backrest, limbs="none"))`` (the Table 5 arm
  point masses are replaced by the arm models).
* Shoulder node: **T3** (``SHOULDER_NODE``).  The shoulder joint centre is Table 5's
  L-Limb/R-Limb point (x = x_T3, z = 0.5446 m for the reference subject, 9.2 mm below T3), a rigid
  offset on T3 (both shoulders coincide in the sagittal plane).
* Gravity preload: each arm's static shoulder load ``(F_x, F_z, M)`` (``LinearMatrices.
  shoulder_load``; F_x = 0, F_z = -arm weight, M the arm's moment about the shoulder) is put on
  T3 as a *weight-only* point rigidly attached to T3 at the shoulder height and at the fore-aft
  offset ``d = -M/W`` that reproduces M.  The torso equilibrium is solved with it; in the
  linearisation its mass is then removed (the arm's inertia and d'Alembert load come from the
  substructure), while its constraint term ``lambda^T Phi_qq`` stays: that is the geometric
  stiffness ``F_z r_z`` of the dead shoulder force on the rotating offset, the same term
  ``RigidOffset.node_matrices`` adds (so that method is not used, to avoid counting it twice).
* Coupling: arm boundary ``b = [shoulder x, shoulder z, shoulder pitch] = P q_rel``, with
  ``P[0:2]`` the attachment Jacobian of the shoulder point on T3 (``attachment_map``) and
  ``P[2] = -e(T3.th)``: the arm's pitch is positive nose-up (x towards z), the body's ``th``
  positive leaning forward (z towards x).
* Full coordinates ``[q_rel (torso, floor-relative), theta_L, gamma_L, theta_R, gamma_R]``;
  ``M = blkdiag(M_torso, 0) + sum E^T M_arm E`` (same for C, K), the torso constraints
  ``Phi_q`` eliminated by its null space.  Input: floor vertical acceleration ``a`` (torso load
  ``-M_torso T a``, arm load ``E^T F_z a``) and the two lever control torques.

Reduced-order form: :func:`modal_reduce` keeps the modes below ``band_hz`` exactly and the rest as
their static contribution (exact at 0 Hz), which is what the pilot ``LinearModel`` and the FMU use.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg as sla

from ..body import BodyOptions, Body, attachment_map, linearize, torso_builder
from ..body import Subject as BodySubject
from ..body.fastlin import fast_linearize
from ..body.multibody import ModelBuilder
from ..body.params import SeatParams
from ..body.posture import Posture
from ..body.torso import SHOULDER_NODE, posed_point
from ..params import ParameterError
from .anthropometry import Subject as LimbSubject
from .arm import ArmLeverModel, JointImpedance, LinearMatrices
from .bdft import StateSpace

__all__ = ["UpperBodyOptions", "TorsoPart", "torso_part", "WholeBody", "assemble", "modal_reduce",
           "limb_subject", "SHOULDER_POINT"]

#: Table 5 point of the shoulder joint centres (both arms; same x as T3, between T3 and T4).
SHOULDER_POINT = "L-Limb"


@dataclasses.dataclass(frozen=True)
class UpperBodyOptions:
    """Whole-body configuration (seat of seed section 3.3; values in :mod:`fmu_src.body.params`).

    seat : ``'suspended'`` (default: seat on K_s, C_s, eq. 2 cushion) or ``'rigid'``.
    backrest : the five eq. (2) backrest elements T4..T8 (default on).
    band_hz, min_dominance : modes kept exactly by :func:`modal_reduce` (Hz; relative dominance on
        the lever channels), the rest as static correction.
    seat_params : seat, cushion and backrest values (:class:`fmu_src.body.params.SeatParams`).
    posture : seated posture by inverse kinematics (:class:`fmu_src.body.posture.Posture`; default
        10 deg backrest recline, head aligned, IK strain as prestrain).
    """

    seat: str = "suspended"
    backrest: bool = True
    band_hz: float = 30.0
    min_dominance: float = 1e-5
    posture: Posture = Posture()
    seat_params: SeatParams = SeatParams()

    def __post_init__(self):
        if self.seat not in ("rigid", "suspended"):
            raise ParameterError(f"seat must be 'rigid' or 'suspended', got {self.seat!r}")
        if not (math.isfinite(self.band_hz) and self.band_hz > 15.0):
            raise ParameterError(f"band_hz must be > 15 Hz (above the 12.5 Hz BDFT band), got {self.band_hz!r}")
        if not (math.isfinite(self.min_dominance) and 0.0 <= self.min_dominance < 1.0):
            raise ParameterError(f"min_dominance must be in [0, 1), got {self.min_dominance!r}")


def limb_subject(subject: BodySubject) -> LimbSubject:
    """The arm model's subject for a body-model subject (same age, gender, stature, mass)."""
    return LimbSubject(age=subject.age, gender=subject.gender, stature=subject.stature, mass=subject.mass)


@dataclasses.dataclass(frozen=True)
class TorsoPart:
    """Linearised torso with the arms' static loads (floor-relative coordinates, SI).

    ``M`` has the load points' masses removed; ``P`` maps q to each arm's boundary
    ``[shoulder x, z, pitch]`` (``P['left']``, ``P['right']``, 3 x nq); ``N`` null space of
    ``Phi_q``; ``T`` vertical translation; ``shoulder`` shoulder position at equilibrium (m).
    """

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    N: np.ndarray
    T: np.ndarray
    P: Dict[str, np.ndarray]
    shoulder: Tuple[float, float]
    lin: object

    @property
    def deflection(self) -> np.ndarray:
        """Equilibrium minus reference pose (m, rad): a Newton start for similar subjects."""
        return self.lin.equilibrium.q - self.lin.model.reference_q()


def torso_part(subject: BodySubject, loads: Dict[str, np.ndarray], options: UpperBodyOptions,
               deflection: Optional[np.ndarray] = None, fast=True, warm=None,
               hook: Optional[Callable[[ModelBuilder], None]] = None) -> TorsoPart:
    """Torso + seat linearised about the equilibrium under gravity and the arms' shoulder loads.

    ``loads[side] = (F_x, F_z, M)``: static load of that arm on the shoulder (N, N, N.m; M
    positive x towards z), ``side`` in ``('left', 'right')``.  ``deflection``: Newton start as a
    deflection from the reference pose (e.g. another subject's equilibrium deflection, same
    options); ``fast``: :func:`fmu_src.body.fastlin.fast_linearize` (True, default),
    ``"compiled"`` (:func:`fmu_src.body.compiled.compiled_linearize`, all measures as arrays, same
    result to rounding, about 4x faster; ``warm``: its :class:`~fmu_src.body.compiled.WarmStart`) or False, the full complex-step
    :func:`fmu_src.body.linearize` (same result to 1e-9); ``hook``: called on the
    torso builder before the shoulder loads are added (e.g. the backrest recline of
    :mod:`fmu_src.limbs.nonlinear_upper_body`).
    """
    bld = torso_builder(subject, BodyOptions(seat=options.seat, backrest=options.backrest, limbs="none",
                                             posture=options.posture, seat_params=options.seat_params))
    if hook is not None:
        hook(bld)
    sb = bld.info["scaled"]
    xs, zs = posed_point(bld, SHOULDER_NODE, sb.coords[SHOULDER_POINT])
    node = bld.body_index(SHOULDER_NODE)
    g = bld.gravity
    load_bodies = []
    for side, (fx, fz, mom) in loads.items():
        if abs(fx) > 1e-9 * max(1.0, abs(fz)) or fz >= 0.0:
            raise ParameterError(f"{side} arm shoulder load must be a downward weight with no fore-aft "
                                 f"force at trim, got F_x={fx:g} N, F_z={fz:g} N")
        w = -fz
        j = bld.add_body(Body(f"{side}_arm.load", "point", w / g, 0.0, xs - mom / w, zs))
        bld.rigid_attach(f"{side}_arm.load", j, node)
        load_bodies.append(j)
    model = bld.build()
    if fast:
        q0 = None if deflection is None or len(deflection) != model.nq else model.reference_q() + deflection
        if fast == "compiled":
            from ..body.compiled import compiled_linearize
            lin = compiled_linearize(model, q0, warm)
        else:
            lin = fast_linearize(model, q0)
    else:
        lin = linearize(model)
    M = lin.M.copy()
    for j in load_bodies:
        off = model.offsets[j]
        M[off:off + 2, off:off + 2] = 0.0
    t3 = model.body_index(SHOULDER_NODE)
    b = model.bodies[t3]
    amap = attachment_map(lin, SHOULDER_NODE, (xs - b.x0, zs - b.z0))
    P = np.zeros((3, model.nq))
    P[:2] = amap["jacobian"]
    P[2, model.coord(f"{SHOULDER_NODE}.th")] = -1.0
    N = sla.null_space(lin.G)
    return TorsoPart(M=M, D=lin.D, K=lin.K, N=N, T=lin.T, P={s: P for s in loads},
                     shoulder=amap["position"], lin=lin)


@dataclasses.dataclass(frozen=True)
class WholeBody:
    """Assembled, null-space-reduced whole body ``M y'' + C y' + K y = F u`` (SI).

    ``u = [floor_accel_z (m/s2), collective_torque (N.m), cyclic_torque (N.m)]``; ``out[name]``
    is the row selecting a generalised coordinate of interest from ``y`` (``collective_delta``,
    ``collective_hand``, ``cyclic_long_delta``, ``cyclic_hand``, ``shoulder_x``, ``shoulder_z``,
    ``shoulder_pitch``: shoulder displacement relative to the floor, arm convention).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    F: np.ndarray
    out: Dict[str, np.ndarray]
    arms: Dict[str, ArmLeverModel]

    def frf(self, name: str, freq_hz, column: int = 0) -> np.ndarray:
        """Complex response of coordinate ``name`` per input ``column`` (direct solve, exact)."""
        out = []
        for f in np.atleast_1d(np.asarray(freq_hz, float)):
            w = 2 * math.pi * f
            out.append(self.out[name] @ np.linalg.solve(-w * w * self.M + 1j * w * self.C + self.K,
                                                        self.F[:, column]))
        return np.array(out)

    def first_order(self) -> Tuple[np.ndarray, np.ndarray]:
        """``x' = A x + B u`` with ``x = [y, y']``."""
        n = self.M.shape[0]
        X = np.linalg.solve(self.M, np.hstack((self.K, self.C, self.F)))   # one factorisation of M
        Mi_K, Mi_C, Mi_F = X[:, :n], X[:, n:2 * n], X[:, 2 * n:]
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi_K, -Mi_C]])
        B = np.vstack((np.zeros_like(self.F), Mi_F))
        return A, B


def assemble(torso: TorsoPart, arms: Dict[str, ArmLeverModel],
             arm_lins: Optional[Dict[str, LinearMatrices]] = None) -> WholeBody:
    """Attach the arm substructures (``arms['left']`` on the collective, ``arms['right']`` on the
    cyclic; either may be absent) to ``torso`` and reduce to the torso's null space."""
    nq = torso.M.shape[0]
    sides = [s for s in ("left", "right") if s in arms]
    n = nq + 2 * len(sides)
    M = np.zeros((n, n))
    C = np.zeros((n, n))
    K = np.zeros((n, n))
    M[:nq, :nq], C[:nq, :nq], K[:nq, :nq] = torso.M, torso.D, torso.K
    F = np.zeros((n, 1 + len(sides)))
    F[:nq, 0] = -torso.M @ torso.T
    idx = {}
    for k, side in enumerate(sides):
        lin = (arm_lins or {}).get(side) or arms[side].linear_matrices()
        E = np.zeros((5, n))
        E[:3, :nq] = torso.P[side]
        i0 = nq + 2 * k
        E[3, i0] = E[4, i0 + 1] = 1.0
        M += E.T @ lin.M @ E
        C += E.T @ lin.C @ E
        K += E.T @ lin.K @ E
        F[:, 0] += E.T @ lin.F_z
        F[i0, 1 + k] = 1.0
        idx[side] = i0
    Nt = np.zeros((n, torso.N.shape[1] + 2 * len(sides)))
    Nt[:nq, :torso.N.shape[1]] = torso.N
    Nt[nq:, torso.N.shape[1]:] = np.eye(2 * len(sides))
    red = {k: Nt.T @ v @ Nt for k, v in (("M", M), ("C", C), ("K", K))}
    out = {}
    names = {"left": ("collective_delta", "collective_hand"), "right": ("cyclic_long_delta", "cyclic_hand")}
    for side, i0 in idx.items():
        for j, nm in enumerate(names[side]):
            e = np.zeros(n)
            e[i0 + j] = 1.0
            out[nm] = e @ Nt
    P = next(iter(torso.P.values())) if torso.P else None
    if P is not None:
        for k, nm in enumerate(("shoulder_x", "shoulder_z", "shoulder_pitch")):
            out[nm] = np.concatenate((P[k], np.zeros(n - nq))) @ Nt
    Fu = Nt.T @ F
    # Pad the torque columns so column 1 is always the collective and 2 the cyclic.
    Fp = np.zeros((Fu.shape[0], 3))
    Fp[:, 0] = Fu[:, 0]
    for k, side in enumerate(sides):
        Fp[:, 1 if side == "left" else 2] = Fu[:, 1 + k]
    return WholeBody(M=red["M"], C=red["C"], K=red["K"], F=Fp, out=out, arms=dict(arms))


def modal_reduce(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, band_hz: float,
                 min_dominance: float = 0.0, channels: Sequence[Tuple[int, int]] = ()
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Modal truncation with static correction.

    Kept exactly: modes with ``|s| <= 2 pi band_hz`` whose dominance ``|c_k b_k| / |Re s_k|`` on
    at least one ``(output, input)`` of ``channels`` is ``>= min_dominance`` times that channel's
    largest (all channels when none given).  Complex pairs become real 2x2 blocks
    ``[[sr, -si], [si, sr]]``.  Every other mode is replaced by its 0 Hz contribution
    ``-c_k b_k / s_k`` added to D, so the reduced model is exact at 0 Hz.
    """
    lam, V = np.linalg.eig(A)
    Bm, Cm = np.linalg.solve(V, B), C @ V
    wmax = 2 * math.pi * band_hz
    chans = list(channels) or [(i, j) for i in range(C.shape[0]) for j in range(B.shape[1])]
    ii, jj = np.array([c[0] for c in chans]), np.array([c[1] for c in chans])
    dom = np.abs(Cm[ii, :].T * Bm[:, jj]) / np.maximum(np.abs(lam.real), 1e-12)[:, None]
    dom = dom / np.maximum(dom.max(axis=0, initial=0.0), 1e-300)
    drop = (np.abs(lam) > wmax) | (dom.max(axis=1, initial=0.0) < min_dominance)
    Dr = np.array(D, dtype=complex) - (Cm[:, drop] / lam[drop]) @ Bm[drop]
    # Kept modes in eigenvalue order: a real one as a 1x1 block, a complex pair (the member with
    # Im s > 0) as x_k = b_k u/(s - s_k) in real coordinates (Re, Im), y = 2 Re(c_k x_k).
    kept = np.flatnonzero(~drop)
    lk = lam[kept]
    real = np.abs(lk.imag) <= 1e-9 * np.maximum(1.0, np.abs(lk))
    use = real | (lk.imag > 0)
    k, real, lk = kept[use], real[use], lk[use]
    size = np.where(real, 1, 2)
    i = np.cumsum(size) - size                      # first state of each block
    nx = int(size.sum())
    Ar, Br, Cr = np.zeros((nx, nx)), np.zeros((nx, B.shape[1])), np.zeros((C.shape[0], nx))
    Ar[i, i] = lk.real
    Br[i] = Bm[k].real
    c, j = ~real, i[~real]
    Ar[j + 1, j + 1] = lk.real[c]
    Ar[j, j + 1], Ar[j + 1, j] = -lk.imag[c], lk.imag[c]
    Br[j + 1] = Bm[k[c]].imag
    Cr[:, i[real]] = Cm[:, k[real]].real
    Cr[:, j], Cr[:, j + 1] = 2 * Cm[:, k[c]].real, -2 * Cm[:, k[c]].imag
    return Ar, Br, Cr, Dr.real


def state_space(wb: WholeBody, band_hz: Optional[float] = None) -> StateSpace:
    """The whole body as a :class:`~fmu_src.limbs.bdft.StateSpace` (floor_accel_z,
    collective_torque, cyclic_torque -> lever deltas); ``band_hz`` set: modal ROM."""
    A, B = wb.first_order()
    n = wb.M.shape[0]
    names = [k for k in ("collective_delta", "cyclic_long_delta", "shoulder_z", "shoulder_pitch") if k in wb.out]
    C = np.vstack([np.concatenate((wb.out[k], np.zeros(n))) for k in names])
    D = np.zeros((len(names), 3))
    if band_hz is not None:
        A, B, C, D = modal_reduce(A, B, C, D, band_hz)
    nx = A.shape[0]
    return StateSpace(A=A, B=B, C=C, D=D, states=tuple(f"x{i}" for i in range(nx)),
                      inputs=("floor_accel_z", "collective_torque", "cyclic_torque"), outputs=tuple(names),
                      state_units=("1",) * nx, input_units=("m/s2", "N.m", "N.m"),
                      output_units=tuple("m" if k == "shoulder_z" else "rad" for k in names))


def arm_impedance_for(arm: ArmLeverModel, joints: JointImpedance) -> ArmLeverModel:
    """``arm`` with another joint impedance (geometry, masses and lever kept)."""
    return dataclasses.replace(arm, joints=joints)
