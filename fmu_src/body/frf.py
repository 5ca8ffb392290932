"""Apparent mass and seat-to-head transmissibility (seed section 6.1, eqs. 21-22).

* AM(f) = F_seat / a_seat (kg): vertical force from the seat (rigid seat) or floor (suspended seat)
  on the body per unit vertical acceleration of that point; AM(0) = modelled mass.
* STHT(f) = a_head,z / a_seat (vertical, the Head node = head centre of mass, Table 5).

:func:`frequency_response` solves the bordered linear system of the constrained model in relative
coordinates at each frequency; :func:`frequency_response_ground` is an independent path (absolute
coordinates, the linearised ground-reaction force and B_u, B_ud).  :func:`h1_estimate` runs the
null-space ODE in the time domain under random seat acceleration (exact ZOH discretisation) and
estimates both with the H1 estimator of eq. (21), H1 = S_ay / S_aa (scipy.signal.csd / welch).
"""
from __future__ import annotations

import dataclasses
from typing import Dict

import numpy as np
import scipy.linalg as sla

from .descriptor import LinearModel, cs_jacobian, nullspace_system
from .multibody import seat_force

__all__ = ["frequency_response", "frequency_response_ground", "resonance_peak", "H1Result", "h1_estimate",
           "rom_error", "state_space_nullspace"]


def _bordered_solve(lin: LinearModel, s: np.ndarray, rhs_q: np.ndarray) -> np.ndarray:
    """Solve [s^2 M + s D + K, G^T; G, 0] [q; lambda] = [rhs_q(s); 0] for a vector of s (batched)."""
    nq, nc = lin.M.shape[0], lin.G.shape[0]
    out = np.empty((s.size, nq), complex)
    for lo in range(0, s.size, 32):
        sk = s[lo:lo + 32][:, None, None]
        J = np.zeros((sk.shape[0], nq + nc, nq + nc), complex)
        J[:, :nq, :nq] = sk * sk * lin.M + sk * lin.D + lin.K
        J[:, :nq, nq:] = lin.G.T
        J[:, nq:, :nq] = lin.G
        rhs = np.zeros((sk.shape[0], nq + nc, 1), complex)
        rhs[:, :nq, 0] = rhs_q[lo:lo + 32]
        out[lo:lo + 32] = np.linalg.solve(J, rhs)[:, :nq, 0]
    return out


def frequency_response(lin: LinearModel, freqs_hz, method: str = "nullspace") -> Dict[str, np.ndarray]:
    """AM (kg) and STHT (-) at ``freqs_hz`` from the linear model (relative coordinates).

    ``method='nullspace'``: (s^2 M_N + s D_N + K_N) y = b_N, q_r = N y (fast);
    ``'bordered'``: the constrained system with its multipliers.  Both are the same model.
    """
    f = np.atleast_1d(np.asarray(freqs_hz, float))
    s = 2j * np.pi * f
    if method == "bordered":
        qr = _bordered_solve(lin, s, np.tile(-lin.M @ lin.T, (f.size, 1)))
    elif method == "nullspace":
        ns = lin.nullspace
        J = s[:, None, None] ** 2 * ns["M"] + s[:, None, None] * ns["D"] + ns["K"]
        y = np.linalg.solve(J, np.tile(ns["b"].astype(complex), (f.size, 1))[:, :, None])[:, :, 0]
        qr = y @ ns["N"].T
    else:
        raise ValueError(f"method must be 'nullspace' or 'bordered', got {method!r}")
    am = lin.total_mass + s * s * (qr @ (lin.M @ lin.T))
    st = 1.0 + s * s * qr[:, lin.index("Head.z")]
    return {"freq_hz": f, "am": am, "stht": st}


def frequency_response_ground(lin: LinearModel, freqs_hz) -> Dict[str, np.ndarray]:
    """AM from the linearised ground reaction in absolute coordinates (independent check)."""
    model, q = lin.model, lin.equilibrium.q
    zero = np.zeros(model.nq)
    Fq = cs_jacobian(lambda x: np.atleast_1d(seat_force(model, x, zero)), q)[0]
    Fqd = cs_jacobian(lambda v: np.atleast_1d(seat_force(model, q, v)), zero)[0]
    Fu = float(np.imag(seat_force(model, q, zero, 1e-30j, 0.0)) / 1e-30)
    Fud = float(np.imag(seat_force(model, q, zero, 0.0, 1e-30j)) / 1e-30)
    f = np.atleast_1d(np.asarray(freqs_hz, float))
    s = 2j * np.pi * f
    qu = _bordered_solve(lin, s, lin.B_u[None, :] + s[:, None] * lin.B_ud[None, :])   # q per unit u
    force = qu @ Fq + s * (qu @ Fqd) + Fu + s * Fud                                     # N per m of u
    with np.errstate(divide="ignore", invalid="ignore"):
        am = force / (s * s)
    return {"freq_hz": f, "am": am}


def resonance_peak(lin: LinearModel, which: str = "am", band=(0.5, 20.0), n: int = 160) -> Dict[str, float]:
    """Frequency (Hz) and magnitude of the largest |AM| or |STHT| in ``band``."""
    grid = np.geomspace(band[0], band[1], n)
    mag = np.abs(frequency_response(lin, grid)[which])
    k = int(np.argmax(mag))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, n - 1)]
    if 0 < k < n - 1:
        import scipy.optimize as sopt   # here: scipy.optimize and scipy.signal cost a subject run 0.4 s of imports
        res = sopt.minimize_scalar(lambda x: -abs(frequency_response(lin, [x])[which][0]), bounds=(lo, hi),
                                   method="bounded", options={"xatol": 1e-6})
        fpk, mpk = float(res.x), float(-res.fun)
    else:
        fpk, mpk = float(grid[k]), float(mag[k])
    return {"freq_hz": fpk, "magnitude": mpk}


def state_space_nullspace(lin: LinearModel):
    """Continuous (A, B, C, D) of the null-space ODE: input a, outputs (F_seat, a_head)."""
    ns = nullspace_system(lin)
    N, Mn, Dn, Kn, bn = ns["N"], ns["M"], ns["D"], ns["K"], ns["b"]
    n = Mn.shape[0]
    Minv = np.linalg.inv(Mn)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ Kn, -Minv @ Dn]])
    B = np.concatenate([np.zeros(n), Minv @ bn])
    acc = np.vstack([lin.T @ lin.M @ N, N[lin.index("Head.z")]])   # outputs per unit y''
    C = acc @ A[n:, :]
    D = acc @ B[n:] + np.array([lin.total_mass, 1.0])
    return A, B, C, D


@dataclasses.dataclass(frozen=True)
class H1Result:
    freq_hz: np.ndarray
    am: np.ndarray
    stht: np.ndarray
    coherence: np.ndarray
    fs: float
    duration: float


def h1_estimate(lin: LinearModel, duration: float = 120.0, fs: float = 400.0, nperseg: int = 8192,
                rms: float = 1.0, seed: int = 0) -> H1Result:
    """Time-domain run of the null-space ODE under Gaussian white seat acceleration (``rms`` m/s2,
    held over each sample, t = n/fs) and H1 = S_ay/S_aa (eq. 21) for y = F_seat and a_head."""
    if duration <= 0 or fs <= 0:
        raise ValueError(f"duration and fs must be > 0, got {duration}, {fs}")
    A, B, C, D = state_space_nullspace(lin)
    dt = 1.0 / fs
    nstep = int(round(duration * fs))
    n = A.shape[0]
    # exact ZOH: expm([[A, B], [0, 0]] dt)
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n] = A * dt, B * dt
    phi = sla.expm(big)
    Ad, Bd = phi[:n, :n], phi[:n, n]
    a = np.random.default_rng(seed).normal(0.0, rms, nstep)
    x = np.zeros(n)
    y = np.empty((nstep, 2))
    for k in range(nstep):
        y[k] = C @ x + D * a[k]
        x = Ad @ x + Bd * a[k]
    import scipy.signal as ssig
    kw = dict(fs=fs, nperseg=nperseg, window="hann")
    f, saa = ssig.welch(a, **kw)
    _, saf = ssig.csd(a, y[:, 0], **kw)
    _, sah = ssig.csd(a, y[:, 1], **kw)
    _, coh = ssig.coherence(a, y[:, 0], **kw)
    # csd(x, y) = conj(X) Y: H1 = S_ay / S_aa
    return H1Result(f, saf / saa, sah / saa, coh, fs, duration)


def rom_error(lin: LinearModel, rom, band=(0.5, 12.5), n: int = 300) -> Dict[str, float]:
    """Max relative FRF error |H_rom - H|/|H| of AM and STHT over ``band`` (Hz)."""
    f = np.linspace(band[0], band[1], n)
    full = frequency_response(lin, f)
    am, st = rom.frf(f)
    return {"am": float(np.max(np.abs(am - full["am"]) / np.abs(full["am"]))),
            "stht": float(np.max(np.abs(st - full["stht"]) / np.abs(full["stht"])))}
