"""Seated posture by inverse kinematics (Z20 section 5.1, Fig. 7): recline, head alignment, prestrain.

The seed finds the seated configuration as a static problem with *ergonomy* springs on the redundant
coordinates (eq. 9-10) while imposed motions are met; for the spine the intervertebral elements
themselves are the ergonomy springs.  The straining of the elements in that configuration is stored
and added to them as prestrain, so the posture is what the elements are unstrained in.

Here (sagittal model, :class:`Posture`):

* **Imposed motions** (exact, as two extra algebraic equations psi = alpha of eq. 10): the T4-T8 chord lies along the backrest, reclined ``recline_deg`` aft of the vertical (Z20
  Fig. 7: 10 deg; section 6.2: "about 10 deg is typical in helicopters"), and the head's local z
  axis is aligned with the global z axis (Fig. 7's head alignment, ``head_align``).  The pelvis sits
  on a rigid seat through the buttock element.
* **Ergonomy springs**: every element of the torso (intervertebral K_a, K_by, viscera, buttocks), as
  the seed does for the spine; gravity is off (eq. 9 is the springs' energy only).  The solution is
  the minimum-energy posture meeting the imposed motions (:func:`solve_posture`).
* **Prestrain**: the model is then assembled at the posed configuration (every body at its posed
  pose, every element measured from it), i.e. each element carries the IK strain as prestrain.  The
  gravity equilibrium is solved from there, so gravity and the seat contacts load the posed body.

The Table 5 thoracic chord T4-T8 leans 9.9 deg *forward*, so a 10 deg recline turns the trunk about
20 deg aft; the head, 15.8 deg forward in Table 5, is turned back to the vertical.

Subjects: the geometry scales isotropically with the stature (:mod:`.scaling`), so the reference
subject's posed configuration scaled by lambda meets the imposed angles exactly for every subject;
it is used for all of them (the split of the rotation between joints is the reference subject's:
an assumption that keeps a population's subject a single Newton solve).
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Callable, Dict, Tuple

from . import tables as T
from .compiled import CompiledModel, compiled_equilibrium
from .fastlin import fast_equilibrium
from .multibody import GROUND, Measure, ModelBuilder, PointRef
from .nonlinear import one_blas_thread

__all__ = ["Posture", "TABLE5_POSTURE", "solve_posture", "posed_coordinates", "posed_point", "chord_recline_deg", "MAX_RECLINE_DEG"]

#: Largest backrest recline accepted (deg).
MAX_RECLINE_DEG = 30.0


@dataclasses.dataclass(frozen=True)
class Posture:
    """Seated posture.

    recline_deg : backrest recline aft of the vertical (deg, 0..30; Z20 Fig. 7 and section 6.2: 10).
    head_align : align the head's local z axis with the global z axis (Z20 section 5.1).
    ik : False keeps Table 5's pose (no IK, no prestrain; the validation experiments' upright pose).
    """

    recline_deg: float = 10.0
    head_align: bool = True
    ik: bool = True

    def __post_init__(self):
        r = self.recline_deg
        if not (isinstance(r, (int, float)) and math.isfinite(r) and 0.0 <= r <= MAX_RECLINE_DEG):
            raise ValueError(f"recline must be an angle in [0, {MAX_RECLINE_DEG:g}] deg, got {r!r}")

    @property
    def recline_rad(self) -> float:
        return math.radians(self.recline_deg)


#: Table 5's pose as printed (the validation cases; no IK).
TABLE5_POSTURE = Posture(recline_deg=0.0, head_align=False, ik=False)


@functools.lru_cache(maxsize=16)
def solve_posture(recline_deg: float, head_align: bool,
                  table5_builder: Callable[[], ModelBuilder]) -> Dict[str, Tuple[float, float, float]]:
    """Minimum-energy posture of the reference subject (see the module docstring).

    ``table5_builder()`` returns the reference subject's torso on a rigid seat, without gravity, at
    the Table 5 pose (:func:`fmu_src.body.torso.torso_builder` passes it; no import cycle).
    Returns ``{body: (x, z, theta)}`` for every spine body, viscera and limb point of Table 5
    (point bodies have theta 0), in the Table 5 frame (m, rad).
    """
    bld = table5_builder()
    t4, t8, head = bld.body_index("T4"), bld.body_index("T8"), bld.body_index("Head")
    base = bld.build()
    q = base.reference_q()
    th_head0 = base.bodies[head].theta0
    rho_end = math.radians(recline_deg)
    x4, z4, x8, z8 = (base.bodies[t4].x0, base.bodies[t4].z0, base.bodies[t8].x0, base.bodies[t8].z0)
    rho0 = -math.atan2(x4 - x8, z4 - z8)           # Table 5 chord recline (-9.9 deg: leaning forward)
    # continuation in small steps of the imposed motions (the damped Newton limits each step)
    n = max(1, int(math.ceil(max(abs(rho_end - rho0), abs(th_head0) if head_align else 0.0) / math.radians(2.0))))
    for k in range(1, n + 1):
        f = k / n
        rho = rho0 + f * (rho_end - rho0)
        # chord T8 -> T4 along the backrest line (-sin rho, cos rho): its component on the normal
        # (cos rho, sin rho) vanishes (frame angle -rho: e_x = (cos rho, sin rho))
        extra = [("ik.recline", Measure("rel", PointRef(t8), PointRef(t4), "x", (), -rho, 0.0))]
        if head_align:
            # absolute head angle (GROUND has no angle): imposed, not a joint to the moving ground
            extra.append(("ik.head", Measure("rot", PointRef(GROUND), PointRef(head), ref=(1 - f) * th_head0)))
        model = dataclasses.replace(base, constraints=base.constraints + tuple(extra))
        q = _equilibrium(model, q)
    out = {}
    for b, off in zip(model.bodies, model.offsets):
        out[b.name] = (float(q[off]), float(q[off + 1]), float(q[off + 2]) if b.kind == "rigid" else 0.0)
    # limb points: rigid to T3 at their Table 5 offset
    x3, z3 = T.TABLE5["T3"][4], T.TABLE5["T3"][6]
    th3_ref = model.bodies[model.body_index("T3")].theta0
    px, pz, th3 = out["T3"]
    dth = th3 - th3_ref
    c, s = math.cos(dth), math.sin(dth)
    for n in T.LIMB_NODES:
        dx, dz = T.TABLE5[n][4] - x3, T.TABLE5[n][6] - z3
        # rotation by +dth about y: (x, z) -> (x c + z s, -x s + z c) (theta positive tilts z towards x)
        out[n] = (px + dx * c + dz * s, pz - dx * s + dz * c, 0.0)
    return out


def _equilibrium(model, q):
    """The IK step's Newton solve: with every measure compiled into arrays (:mod:`.compiled`, the same
    iteration as :func:`.fastlin.fast_equilibrium`; the posture equals it to 1e-16 and is 15x faster,
    issue 27: the reference subject's posture was 0.6 s of a population's serial start), element by
    element for a model the compiled form does not cover."""
    with one_blas_thread():   # the same bits whoever fills the cache (see torso_for)
        try:
            cm = CompiledModel(model)
        except NotImplementedError:
            return fast_equilibrium(model, q, max_iter=60).q
        return compiled_equilibrium(cm, q, max_iter=60).q


def posed_coordinates(posture: Posture, length_scale: float,
                      table5_builder: Callable[[], ModelBuilder]) -> Dict[str, Tuple[float, float, float]]:
    """Posed ``(x, z, theta)`` of every Table 5 body for a subject of ``length_scale`` lambda
    (the reference subject's IK posture scaled by lambda; see the module docstring)."""
    ref = solve_posture(float(posture.recline_deg), bool(posture.head_align), table5_builder)
    return {n: (x * length_scale, z * length_scale, th) for n, (x, z, th) in ref.items()}


def posed_point(bld: ModelBuilder, node: str, point) -> tuple:
    """Posed global position of the material point of ``node`` that is at ``point`` (x, z) in the
    Table 5 pose (m): the body's rigid motion from its Table 5 pose to its posed pose (both in
    ``bld.info``, set by :func:`fmu_src.body.torso.torso_builder`) applied to it."""
    x0, z0, th0 = bld.info["table5_pose"][node]
    x1, z1, th1 = bld.info["pose"][node]
    d = th1 - th0
    c, s = math.cos(d), math.sin(d)
    dx, dz = point[0] - x0, point[1] - z0
    return (x1 + dx * c + dz * s, z1 - dx * s + dz * c)


def chord_recline_deg(coords: Dict[str, Tuple[float, ...]]) -> float:
    """Recline of the T4-T8 chord aft of the vertical (deg) for positions ``coords[name] = (x, z, ...)``."""
    (x4, z4), (x8, z8) = coords["T4"][:2], coords["T8"][:2]
    return -math.degrees(math.atan2(x4 - x8, z4 - z8))
