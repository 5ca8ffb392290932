"""Stacked loop matrices (:class:`~couplings.batch.engine.LoopStack`) from study parameters.

The pilot and the bare vehicle (no actuator, no delay) of all
configurations are built at once as stacked arrays from the models' closed
forms (:mod:`couplings.batch.closed_forms`: the same functions
:func:`couplings.analysis.linear.pilot_linear` and
:func:`couplings.analysis.linear.vehicle_linear` use, evaluated on arrays), with
no Python loop per configuration.  Configurations those checks reject, and
pilot models without an array form (``geometric``), go through the
per-configuration path (:func:`assemble_serial`: one ``pilot_linear`` /
``vehicle_linear`` per distinct parameter set, memoised), which is also the
reference the tests compare with.  The actuator lag and the pitch delay are
then added as array operations over all configurations:

* actuator ``1/(tau s + 1)`` in series before the vehicle: with ``x_a`` the
  actuator output, ``A = [[A0, b0], [0, -1/tau]]``, ``b = [0, 1/tau]``,
  ``c = [c0, d0]``, ``d = 0``: exactly the vehicle model's own ``theta_act``
  state (:func:`fmu_src.vehicle.model.linear_matrices` with ``actuator_tau > 0``);
* Pade delay in series before that: python-control's ``pade(1, order)``
  realised once (``tf2ss``) for a unit delay and scaled in time,
  ``A_T = A_1/T, b_T = b_1/T, c_T = c_1, d_T = d_1`` (since
  ``H_T(s) = H_1(sT)``), the same transfer function as
  :func:`couplings.analysis.loop.build_loop`'s ``control.pade(T, order)``.

Configurations without lag or delay get decoupled padding states instead
(see :func:`couplings.batch.engine.pad_system`), so one stack holds them all.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Tuple

import numpy as np

from fmu_src.params import ParameterError
from fmu_src.vehicle import model as vm

from couplings.analysis import linear
from . import closed_forms
from .engine import LoopStack
from .siso import pilot_siso, vehicle_siso

__all__ = ["AssembledStack", "assemble", "assemble_serial", "pilot_siso", "vehicle_siso", "unit_pade"]

PADE_ORDER = 4


@dataclass(frozen=True)
class AssembledStack:
    """A stack plus the configurations that could not be built.

    ``stack`` holds only the valid configurations (``valid`` indexes them in
    the input order); ``invalid_reason[i]`` is '' for valid ones.
    """

    stack: Optional[LoopStack]
    valid: np.ndarray
    invalid_reason: Tuple[str, ...]


@functools.lru_cache(maxsize=8)
def unit_pade(order: int = PADE_ORDER):
    """State space (A, b, c, d) of the [order/order] Pade approximant of a 1 s delay.

    ``exp(-s) ~ sum_k (-1)^k a_k s^k / sum_k a_k s^k`` with ``a_k = (2n-k)! n! / ((2n)! k! (n-k)!)``
    (the closed form python-control's ``pade`` evaluates), in controllable canonical form.  Written
    out here because importing python-control costs a population's serial start 0.6 s (issue 27);
    ``tests/test_batch_engine.py`` compares it with ``control.pade`` for several delays.
    """
    n = int(order)
    if n < 1:
        raise ValueError(f"Pade order must be >= 1, got {order!r}")
    a = np.array([math.factorial(2 * n - k) * math.factorial(n)
                  / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k)) for k in range(n + 1)])
    den = a[::-1] / a[n]                                   # s^n + ... (monic, highest power first)
    num = (a * (-1.0) ** np.arange(n + 1))[::-1] / a[n]
    A = np.zeros((n, n))
    A[0] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    b = np.zeros(n)
    b[0] = 1.0
    d = float(num[0])
    c = num[1:] - d * den[1:]
    return A, b, c, d


class _Cache:
    """Memoised pilot and bare-vehicle SISO systems keyed by their parameter values."""

    def __init__(self, base):
        self.base = base
        self.subject = None
        if linear.is_subject_pilot(base.pilot_model):  # upper-body: subject.<field> overrides (batch.subjects)
            from couplings.analysis.limbs_pilot import resolve_subject
            self.subject, self.pilot_params = resolve_subject(base.pilot_subject or None), None
        else:
            self.pilot_params = base.pilot_params()
        self.vehicle_params = base.vehicle_params()
        self.pilots: Dict[tuple, object] = {}
        self.vehicles: Dict[tuple, object] = {}

    def pilot(self, fields: Mapping[str, float]):
        key = tuple(sorted(fields.items()))
        if key not in self.pilots and self.subject is not None:
            from .subjects import subject_pilot
            self.pilots[key] = subject_pilot(self.subject, fields, self, settings=self.base.pilot_settings())
        if key not in self.pilots:
            try:
                params = self.pilot_params.replace(**fields) if fields else self.pilot_params
                self.pilots[key] = pilot_siso(linear.pilot_linear(self.base.pilot_model, params))
            except (ParameterError, ValueError) as exc:
                self.pilots[key] = f"pilot: {exc}"
        return self.pilots[key]

    def vehicle(self, fields: Mapping[str, float], amf: float):
        key = tuple(sorted(fields.items())) + (("apparent_mass_factor", amf),)
        if key not in self.vehicles:
            try:
                params = self.vehicle_params.replace(**fields) if fields else self.vehicle_params
                opts = vm.VehicleOptions(include_coning=self.base.include_coning,
                                         quasi_steady_inflow=self.base.quasi_steady_inflow, apparent_mass_factor=amf)
                lin = linear.vehicle_linear(params, opts)
                self.vehicles[key] = vehicle_siso(lin, vm.active_state_indices(opts))
            except (ParameterError, ValueError) as exc:
                self.vehicles[key] = f"vehicle: {exc}"
        return self.vehicles[key]


def assemble(base, table: Mapping[str, np.ndarray], n: Optional[int] = None) -> AssembledStack:
    """Stack the configurations ``base`` + ``table`` (name -> array of values, one per configuration).

    Vectorised: the pilot and the vehicle of every configuration come from
    :mod:`couplings.batch.closed_forms` in one evaluation; the result equals
    :func:`assemble_serial`'s (same reasons, matrices to rounding).
    """
    return _assemble(base, table, n, vectorised=True)


def assemble_serial(base, table: Mapping[str, np.ndarray], n: Optional[int] = None) -> AssembledStack:
    """:func:`assemble` with one ``pilot_linear`` / ``vehicle_linear`` per distinct parameter set (the reference)."""
    return _assemble(base, table, n, vectorised=False)


def _assemble(base, table, n, vectorised: bool) -> AssembledStack:
    from .space import resolve_parameter
    cols = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in table.items()}
    if n is None:
        n = len(next(iter(cols.values()))) if cols else 1
    kinds = {k: resolve_parameter(k, base.pilot_model) for k in cols}
    opt = {"gearing": base.gearing, "actuator_tau": base.actuator_tau, "delay": base.delay,
           "apparent_mass_factor": 1.0}
    opt = {k: cols[k] if k in cols else np.full(n, float(v)) for k, v in opt.items()}
    reasons = np.full(n, "", dtype=object)
    reasons[~(opt["gearing"] > 0)] = "gearing must be > 0 rad/rad"
    reasons[~((opt["actuator_tau"] >= 0) & (opt["delay"] >= 0))] = "actuator_tau and delay must be >= 0 s"
    reasons[~(opt["apparent_mass_factor"] > 0)] = "apparent_mass_factor must be > 0"
    cache = _Cache(base)
    pil = {kinds[k].field: cols[k] for k in cols if kinds[k].kind in ("pilot", "subject")}
    veh = {kinds[k].field: cols[k] for k in cols if kinds[k].kind == "vehicle"}
    amf = opt["apparent_mass_factor"]
    pilot = None
    if vectorised:
        pilot = _vectorised(closed_forms.pilot_arrays(base.pilot_model, cache.pilot_params, pil, n),
                            lambda i: cache.pilot({f: v[i] for f, v in pil.items()}))
    if pilot is None:
        pilot = _serial(pil, n, lambda row: cache.pilot(dict(zip(pil, row))))
    if vectorised:
        arrays = closed_forms.vehicle_arrays(cache.vehicle_params, veh, n, include_coning=base.include_coning,
                                             quasi_steady_inflow=base.quasi_steady_inflow, apparent_mass_factor=amf)
        vehicle = _vectorised(arrays, lambda i: cache.vehicle({f: v[i] for f, v in veh.items()}, float(amf[i])))
    else:
        vcols = dict(veh, apparent_mass_factor=amf)
        vehicle = _serial(vcols, n, lambda row: cache.vehicle(dict(zip(veh, row[:-1])), float(row[-1])))
    for _, why in (pilot, vehicle):
        reasons[(why != "") & (reasons == "")] = why[(why != "") & (reasons == "")]
    valid = reasons == ""
    idx = np.nonzero(valid)[0]
    if idx.size == 0:
        return AssembledStack(None, valid, tuple(str(r) for r in reasons))
    Ap, Bp, Cp, Dp = (a[idx] for a in pilot[0])
    Av, Bv, Cv, Dv = (a[idx] for a in vehicle[0])
    tau, delay = opt["actuator_tau"][idx], opt["delay"][idx]
    modal = series_modal_form(Av, Bv, Cv, Dv, tau, delay)
    if np.any(tau > 0):
        Av, Bv, Cv, Dv = _add_actuator(Av, Bv, Cv, Dv, tau)
    if np.any(delay > 0):
        Av, Bv, Cv, Dv = _add_delay(Av, Bv, Cv, Dv, delay)
    return AssembledStack(LoopStack(Ap, Bp, Cp, Dp, Av, Bv, Cv, Dv, opt["gearing"][idx], vehicle_modal=modal), valid,
                          tuple(str(r) for r in reasons))


def series_modal_form(A0, B0, C0, D0, tau, delay):
    """Modal form (poles, residues) of bare vehicle x lag x Pade, in the state order of the assembled stack.

    With ``V = V0 Lag Pade`` (distinct poles) the residue at a pole of one
    factor is that factor's residue times the other factors there: at a bare
    pole ``r0 Lag(l) Pade(l)``, at the lag pole ``-1/tau``:
    ``(1/tau) V0 Pade``, at a Pade pole ``nu/T``: ``(rho/T) V0 Lag``
    (``Pade_T(s) = d1 + sum (rho/T)/(s - nu/T)`` from :func:`unit_pade`).
    Padding states (no lag / no delay in that configuration) have zero
    residues.  One 4x4 ``eig`` per configuration instead of a 9x9 one; the
    engine checks the result against direct solves of the assembled matrices.
    """
    from .modal import modal_eval, modal_form
    lam0, r0 = modal_form(A0, B0, C0)
    lam, res = [lam0], []
    on_t, on_d = tau > 0, delay > 0
    tau_ = np.where(on_t, tau, 1.0)
    T = np.where(on_d, delay, 1.0)
    nu1, rho1 = _unit_pade_modal()
    d1 = unit_pade()[3]

    def lag(s):
        return np.where(on_t[:, None], 1.0 / (tau_[:, None] * s + 1.0), 1.0)

    def pade(s):
        q = d1 + np.sum((rho1 / T[:, None, None]) / (s[:, :, None] - nu1 / T[:, None, None]), axis=2)
        return np.where(on_d[:, None], q, 1.0)

    def v0(s):
        return modal_eval(lam0, r0, D0, s)[0]

    with np.errstate(all="ignore"):
        res.append(r0 * lag(lam0) * pade(lam0))
        if np.any(on_t):
            p = (-1.0 / tau_)[:, None]
            lam.append(np.where(on_t[:, None], p, -1.0))
            res.append(np.where(on_t[:, None], (1.0 / tau_)[:, None] * v0(p) * pade(p), 0.0))
        if np.any(on_d):
            p = nu1[None, :] / T[:, None]
            lam.append(np.where(on_d[:, None], p, -3.0 - np.arange(nu1.size)[None, :]))
            res.append(np.where(on_d[:, None], (rho1[None, :] / T[:, None]) * v0(p) * lag(p), 0.0))
    return np.concatenate(lam, axis=1), np.concatenate(res, axis=1)


@functools.lru_cache(maxsize=8)
def _unit_pade_modal(order: int = PADE_ORDER):
    from .modal import modal_form
    A, b, c, _ = unit_pade(order)
    lam, res = modal_form(A[None], b[None], c[None])
    return lam[0], res[0]


def _vectorised(arrays, one):
    """((A, b, c, d) stacked, reasons) from closed-form arrays; rejected rows through ``one(i)`` for the message."""
    if arrays is None:
        return None
    ok, A, b, c, d = arrays
    why = np.full(ok.size, "", dtype=object)
    for i in np.nonzero(~ok)[0]:
        sys = one(int(i))
        if isinstance(sys, str):
            why[i] = sys
        else:  # the array checks are stricter than the model's (never expected): take its system
            A[i], b[i], c[i], d[i] = sys
    return (A, b, c, d), why


def _serial(cols: Mapping[str, np.ndarray], n: int, build):
    """((A, b, c, d) stacked over all n rows, reasons): one ``build`` per distinct row of ``cols``."""
    systems, inv = _unique_systems(cols, list(cols), n, build)
    why = np.full(n, "", dtype=object)
    for u, sys in enumerate(systems):
        if isinstance(sys, str):
            why[inv == u] = sys
    good = [s for s in systems if not isinstance(s, str)]
    if not good:
        shape = (n, 1)
        return (np.zeros((n, 1, 1)), np.zeros(shape), np.zeros(shape), np.zeros(n)), why
    A, B, C, D = _stack(good)
    pos = np.maximum(np.cumsum([not isinstance(s, str) for s in systems]) - 1, 0)
    k = pos[inv]
    return (A[k], B[k], C[k], D[k]), why


def _unique_systems(cols, names, n, build):
    """Build one system per distinct row of ``cols[names]``; return (systems, inverse index)."""
    if not names:
        return [build(())], np.zeros(n, dtype=np.int64)
    mat = np.column_stack([cols[k] for k in names])
    rows, inv = np.unique(mat, axis=0, return_inverse=True)
    return [build(tuple(float(v) for v in r)) for r in rows], inv.reshape(-1)


def _stack(systems: List[tuple]):
    from .engine import pad_system
    n = max(s[0].shape[0] for s in systems)
    padded = [pad_system(A, B, C, n) + (D,) for A, B, C, D in systems]
    return tuple(np.array([s[k] for s in padded]) for k in range(4))


def _add_actuator(A0, B0, C0, D0, tau):
    m, n = B0.shape
    on = tau > 0
    A = np.zeros((m, n + 1, n + 1))
    A[:, :n, :n] = A0
    A[:, :n, n] = np.where(on[:, None], B0, 0.0)
    A[:, n, n] = np.where(on, -1.0 / np.where(on, tau, 1.0), -1.0)
    B = np.concatenate([np.where(on[:, None], 0.0, B0), np.where(on, 1.0 / np.where(on, tau, 1.0), 0.0)[:, None]],
                       axis=1)
    C = np.concatenate([C0, np.where(on, D0, 0.0)[:, None]], axis=1)
    D = np.where(on, 0.0, D0)
    return A, B, C, D


def _add_delay(A1, B1, C1, D1, delay):
    Ad1, bd1, cd1, dd1 = unit_pade()
    m, n = B1.shape
    k = Ad1.shape[0]
    on = delay > 0
    T = np.where(on, delay, 1.0)
    A = np.zeros((m, n + k, n + k))
    A[:, :n, :n] = A1
    A[:, :n, n:] = np.where(on[:, None, None], B1[:, :, None] * cd1[None, None, :], 0.0)
    pad = np.diag(-3.0 - np.arange(k))
    A[:, n:, n:] = np.where(on[:, None, None], Ad1[None] / T[:, None, None], pad[None])
    B = np.concatenate([np.where(on[:, None], B1 * dd1, B1), np.where(on[:, None], bd1[None] / T[:, None], 0.0)],
                       axis=1)
    C = np.concatenate([C1, np.where(on[:, None], D1[:, None] * cd1[None], 0.0)], axis=1)
    D = np.where(on, D1 * dd1, D1)
    return A, B, C, D


def assemble_pilots(base, pilots: List[object]) -> AssembledStack:
    """Stack given pilot SISO systems ``(A, b, c, d)`` (or a str reason) with the base vehicle, lag and delay."""
    cache = _Cache(base)
    veh = cache.vehicle({}, 1.0)
    reasons = [p if isinstance(p, str) else (veh if isinstance(veh, str) else "") for p in pilots]
    valid = np.array([not r for r in reasons], dtype=bool)
    idx = np.nonzero(valid)[0]
    if idx.size == 0:
        return AssembledStack(None, valid, tuple(reasons))
    Ap, Bp, Cp, Dp = _stack([pilots[i] for i in idx])
    Av, Bv, Cv = (np.repeat(np.asarray(a, float)[None], idx.size, axis=0) for a in veh[:3])
    Dv = np.full(idx.size, veh[3])
    tau, delay = np.full(idx.size, float(base.actuator_tau)), np.full(idx.size, float(base.delay))
    modal = series_modal_form(Av, Bv, Cv, Dv, tau, delay)
    if base.actuator_tau > 0:
        Av, Bv, Cv, Dv = _add_actuator(Av, Bv, Cv, Dv, tau)
    if base.delay > 0:
        Av, Bv, Cv, Dv = _add_delay(Av, Bv, Cv, Dv, delay)
    return AssembledStack(LoopStack(Ap, Bp, Cp, Dp, Av, Bv, Cv, Dv, np.full(idx.size, base.gearing),
                                    vehicle_modal=modal), valid, tuple(reasons))
