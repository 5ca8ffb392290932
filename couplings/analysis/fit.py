"""Fit a damped oscillation to a time history (frequency, damping of the bounce mode)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DampedFit", "fit_damped_oscillation"]


@dataclass(frozen=True)
class DampedFit:
    """``y ~ A exp(sigma t) cos(omega t + phi) + c0 + c1 t`` over the fitted window.

    Attributes
    ----------
    sigma : float
        Growth rate (1/s); > 0 grows.
    omega : float
        Damped angular frequency (rad/s).
    rms_residual : float
        RMS fit residual relative to the RMS of the oscillation.
    """

    sigma: float
    omega: float
    amplitude: float
    rms_residual: float

    @property
    def frequency_hz(self) -> float:
        return self.omega / (2 * math.pi)

    @property
    def damping(self) -> float:
        return -self.sigma / math.hypot(self.sigma, self.omega)


def fit_damped_oscillation(t: np.ndarray, y: np.ndarray, freq_guess_hz: float) -> DampedFit:
    """Nonlinear least squares of a damped cosine plus a linear drift.

    The drift absorbs the slow heave mode; start the window after the fast
    transients.  ``freq_guess_hz`` seeds the frequency (an FFT peak is used
    when it is closer to the data).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.size < 20:
        raise ValueError(f"need matching t and y with >= 20 samples, got {t.shape} and {y.shape}")
    if not (freq_guess_hz > 0):
        raise ValueError(f"freq_guess_hz must be > 0, got {freq_guess_hz}")
    tt = t - t[0]
    yd = y - np.polyval(np.polyfit(tt, y, 1), tt)
    spec = np.abs(np.fft.rfft(yd * np.hanning(yd.size)))
    freqs = np.fft.rfftfreq(yd.size, d=tt[1] - tt[0])
    band = (freqs > 0.5 * freq_guess_hz) & (freqs < 2.0 * freq_guess_hz)
    f0 = freqs[band][np.argmax(spec[band])] if np.any(band) else freq_guess_hz
    def basis(sig, om):
        env = np.exp(sig * tt)
        return np.column_stack([env * np.cos(om * tt), env * np.sin(om * tt), np.ones_like(tt), tt])

    def residual(v):
        m = basis(*v)
        coef, *_ = np.linalg.lstsq(m, y, rcond=None)
        return m @ coef - y

    # Variable projection: amplitudes and drift are linear, only (sigma, omega) are searched.
    best = None
    for sig0 in (-2.0, -0.5, 0.0, 0.5, 2.0):
        for om0 in (2 * math.pi * f0, 2 * math.pi * freq_guess_hz):
            from scipy.optimize import least_squares   # here: not imported by runs that fit nothing
            sol = least_squares(residual, [sig0, om0], x_scale=[1.0, om0], max_nfev=500)
            if best is None or sol.cost < best.cost:
                best = sol
    sig, om = best.x
    m = basis(sig, om)
    coef, *_ = np.linalg.lstsq(m, y, rcond=None)
    resid = float(np.sqrt(np.mean((m @ coef - y) ** 2)) / (np.std(yd) or 1e-300))
    return DampedFit(sigma=float(sig), omega=float(abs(om)), amplitude=float(math.hypot(coef[0], coef[1])),
                     rms_residual=resid)
