"""ROM extraction, reduction and exports (couplings.rom, couplings.cli_rom).

Independent references used here:

* the closed-loop transfer functions rebuilt from the pilot's and the
  vehicle's own frequency responses (``theta/e = P V / (1 - G P V)`` ...),
  with the Pade delay evaluated from python-control's polynomial coefficients;
* python-control's ``StateSpace`` evaluation for the reduction errors;
* Lyapunov solutions of the *unbalanced* io-scaled system for the Hankel
  singular values;
* the exact zero-order-hold discretisation (``scipy.linalg.expm``) of the
  same LinearModel for the time responses of the C FMUs (FMPy and the C host);
* a small Modelica tokenizer/parser written here for the ``.mo`` export.

The Modelica files were NOT compiled or simulated in OpenModelica (or any
Modelica tool) here; only their structure and numbers are checked.
"""
from __future__ import annotations

import csv
import json
import os
import re
import shutil
import sys
import warnings

import numpy as np
import pytest
from scipy.io import loadmat
from scipy.linalg import expm, solve_continuous_lyapunov

from couplings.analysis import linear
from couplings.analysis import loop
from couplings import rom as R
from couplings.analysis.study import BounceStudy, linear_models

GEARING = 0.3                           # rad/rad, below G_crit (about 0.43 for the defaults)
DELAY_STUDY = BounceStudy(gearing=0.25, delay=0.02, actuator_tau=0.05)
H = 1e-3                                # s, communication step of the FMU checks
N_STEPS = 1500
#: Realistic input amplitudes (input units) so outputs stay O(1e-3..1e4) in SI.
AMPLITUDE = {"floor_accel_z": 1.0, "floor_accel_x": 0.5, "control_torque": 2.0, "blade_pitch_delta": 0.01,
             "thrust_disturbance": 500.0, "blade_pitch_excitation": 0.01}

needs_gcc = pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("gcc") is None,
                               reason="the C FMU needs Linux and gcc")


@pytest.fixture(scope="module")
def roms():
    pilot = R.pilot_rom()
    vehicle = R.vehicle_rom()
    loop_rom = R.loop_rom(BounceStudy(gearing=GEARING))
    loop_delay = R.loop_rom(DELAY_STUDY)
    return {
        "pilot": pilot, "vehicle": vehicle, "loop": loop_rom, "loop_delay": loop_delay,
        "pilot_balanced2": R.reduce_rom(pilot, R.ReductionSettings("balanced", order=2)),
        "pilot_modal2": R.reduce_rom(pilot, R.ReductionSettings("modal", order=2)),
        "loop_modal": R.reduce_rom(loop_rom, R.ReductionSettings("modal")),
        "loop_balanced4": R.reduce_rom(loop_rom, R.ReductionSettings("balanced", order=4)),
        "loop_delay_balanced": R.reduce_rom(loop_delay, R.ReductionSettings("balanced", tolerance=1e-2)),
    }


def _assert_same_model(a: R.Rom, b: R.Rom, rtol=1e-12):
    for name in ("A", "B", "C", "D"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=rtol, atol=0, err_msg=name)
    for name in ("x0", "u0", "y0"):
        np.testing.assert_allclose(getattr(a.linear, name), getattr(b.linear, name), rtol=rtol, atol=0,
                                   err_msg=name)
    for name in ("states", "inputs", "outputs", "state_units", "input_units", "output_units"):
        assert getattr(a.linear, name) == getattr(b.linear, name), name
    assert a.kind == b.kind and a.model_identifier == b.model_identifier
    assert a.descriptions == b.descriptions
    assert a.description == b.description


# ----------------------------------------------------------------------------
# extraction
# ----------------------------------------------------------------------------
def test_pilot_rom_is_the_linearisation_with_fmu_names():
    from fmu_src.pilot.presets import resolve_pilot_params
    from fmu_src.pilot.variables import PILOT_VARIABLES
    rom = R.pilot_rom()
    ref = linear.pilot_linear("2dof", resolve_pilot_params("2dof", "aresi-10pct"))
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(rom, name), getattr(ref, name))
    np.testing.assert_array_equal(rom.linear.y0, ref.y0)
    assert rom.linear.y0[0] == pytest.approx(0.3321318, abs=1e-12)   # collective_angle = trim (rad)
    table = {v.name: v for v in PILOT_VARIABLES}
    for names, units in ((rom.linear.inputs, rom.linear.input_units), (rom.linear.outputs, rom.linear.output_units)):
        for n, u in zip(names, units):
            assert table[n].unit == u
    assert rom.model_identifier == "PilotBiomechanicsRom"


def test_vehicle_rom_drops_bypassed_states_and_keeps_the_response():
    from fmu_src.vehicle.presets import get_vehicle_preset
    rom = R.vehicle_rom()
    full = linear.vehicle_linear(get_vehicle_preset("puma"))
    assert rom.linear.states == ("w", "beta0", "beta0_dot", "dlam")      # theta_act is bypassed (tau = 0)
    assert rom.is_stable()
    f = np.geomspace(0.01, 50, 200)
    for i, out in enumerate(full.outputs):
        for j, inp in enumerate(full.inputs):
            ref = full.frequency_response(inp, out, f)
            np.testing.assert_allclose(rom.frequency_response(f)[:, i, j], ref, rtol=1e-12,
                                       atol=1e-12 * np.max(np.abs(ref)))
    beta0 = full.operating_point["trim.beta0"]
    assert rom.linear.y0[rom.linear.outputs.index("coning_angle")] == pytest.approx(beta0, rel=1e-14)


def test_modal_decomposition_matches_eigenvalues(roms):
    A = roms["pilot"].A
    modes = R.modal_decomposition(A)
    ev = np.linalg.eigvals(A)
    assert sum(m.n_states for m in modes) == A.shape[0]
    np.testing.assert_allclose(sorted(m.frequency_hz for m in modes),
                               sorted(np.abs(ev[ev.imag > 0]) / (2 * np.pi)), rtol=1e-12)
    for m in modes:
        assert m.damping == pytest.approx(-m.eigenvalue.real / abs(m.eigenvalue), rel=1e-15)
    assert [round(m.frequency_hz, 2) for m in modes] == [2.55, 6.76]      # pilot modes (Hz)


@pytest.mark.parametrize("key, study", [("loop", BounceStudy(gearing=GEARING)), ("loop_delay", DELAY_STUDY)])
def test_loop_rom_A_is_closed_loop_matrix(roms, key, study):
    _, _, lp = linear_models(study)
    rom = roms[key]
    # The Pade states are exported divided by delay^k (unit rad); closed_loop_matrix uses the canonical ones.
    s = np.array([study.delay ** int(n.rsplit("_", 1)[1]) if "delay_pade_" in n else 1.0
                  for n in rom.linear.states])
    np.testing.assert_allclose(rom.A, loop.closed_loop_matrix(lp, study.gearing) / s[:, None] * s[None, :],
                               rtol=1e-14, atol=0)
    assert sum("delay_pade_" in n for n in rom.linear.states) == (R.PADE_ORDER if study.delay > 0 else 0)


def _pade_fr(delay, s):
    import control
    num, den = control.pade(delay, R.PADE_ORDER)
    return np.polyval(num, s) / np.polyval(den, s)


@pytest.mark.parametrize("key, study", [("loop", BounceStudy(gearing=GEARING)), ("loop_delay", DELAY_STUDY)])
def test_loop_rom_matches_closed_loop_algebra_of_the_parts(roms, key, study):
    """theta/e = P V/S, az/F = VF/S, ... with S = 1 - G P V, from the open-loop FRFs."""
    rom = roms[key]
    pilot, vehicle, _ = linear_models(study)
    f = np.geomspace(0.1, 30.0, 300)
    s = 2j * np.pi * f
    P = pilot.frequency_response("floor_accel_z", "collective_delta", f)
    Pt = pilot.frequency_response("control_torque", "collective_delta", f)
    V = vehicle.frequency_response("blade_pitch_delta", "cockpit_accel_z", f)
    if study.delay > 0:
        V = V * _pade_fr(study.delay, s)
    VF = vehicle.frequency_response("thrust_disturbance", "cockpit_accel_z", f)
    G = study.gearing
    S = 1.0 - G * P * V
    expected = {
        ("collective_delta", "blade_pitch_excitation"): P * V / S,
        ("collective_delta", "thrust_disturbance"): P * VF / S,
        ("collective_delta", "control_torque"): Pt / S,
        ("cockpit_accel_z", "blade_pitch_excitation"): V / S,
        ("cockpit_accel_z", "thrust_disturbance"): VF / S,
        ("cockpit_accel_z", "control_torque"): V * G * Pt / S,
        ("blade_pitch_delta", "blade_pitch_excitation"): 1.0 / S,
        ("blade_pitch_delta", "thrust_disturbance"): G * P * VF / S,
        ("blade_pitch_delta", "control_torque"): G * Pt / S,
    }
    got = rom.frequency_response(f)
    for (out, inp), ref in expected.items():
        i, j = rom.linear.outputs.index(out), rom.linear.inputs.index(inp)
        np.testing.assert_allclose(got[:, i, j], ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)),
                                   err_msg=f"{out}/{inp}")


def test_loop_rom_other_outputs_and_bad_names():
    rom = R.loop_rom(BounceStudy(gearing=GEARING), outputs=("collective_angle", "coning_angle", "grip_force"))
    p = R.pilot_rom()
    v = R.vehicle_rom()
    np.testing.assert_allclose(rom.linear.y0, [p.linear.y0[0], v.linear.y0[2], p.linear.y0[3]], rtol=1e-15)
    with pytest.raises(ValueError, match="unknown loop output 'lever'"):
        R.loop_rom(outputs=("lever",))
    with pytest.raises(ValueError, match="gearing must be > 0"):
        R.loop_rom(BounceStudy(gearing=-1.0))


def test_unstable_loop_warns_and_balanced_truncation_refuses():
    with pytest.warns(RuntimeWarning, match="unstable at gearing 0.6"):
        rom = R.loop_rom(BounceStudy(gearing=0.6))
    assert not rom.is_stable()
    with pytest.raises(ValueError, match="needs a stable model"):
        R.reduce_rom(rom, R.ReductionSettings("balanced", order=4))


# ----------------------------------------------------------------------------
# reductions
# ----------------------------------------------------------------------------
def _independent_errors(full: R.Rom, red: R.Rom):
    """(max sigma_max of the io-scaled error, channel max abs error) with python-control's evaluation."""
    import control
    rep = red.reduction
    w = 2 * np.pi * rep.freq_hz
    Gf = np.asarray(control.ss(full.A, full.B, full.C, full.D)(1j * w))      # (ny, nu, nf)
    Gr = np.asarray(control.ss(red.A, red.B, red.C, red.D)(1j * w))
    if Gf.ndim == 1:
        Gf, Gr = Gf.reshape(1, 1, -1), Gr.reshape(1, 1, -1)
    E = np.moveaxis(Gf - Gr, -1, 0)                                            # (nf, ny, nu)
    Es = E * rep.input_scale[None, None, :] / rep.output_scale[None, :, None]
    return float(np.max(np.linalg.svd(Es, compute_uv=False)[:, 0])), np.max(np.abs(E), axis=0)


@pytest.mark.parametrize("full_key, key", [("pilot", "pilot_modal2"), ("loop", "loop_modal"),
                                           ("pilot", "pilot_balanced2"), ("loop", "loop_balanced4"),
                                           ("loop_delay", "loop_delay_balanced")])
def test_reported_frf_error_equals_independent_recomputation(roms, full_key, key):
    full, red = roms[full_key], roms[key]
    rep = red.reduction
    assert rep.freq_hz[0] == pytest.approx(0.1) and rep.freq_hz[-1] == pytest.approx(30.0)
    err, ch = _independent_errors(full, red)
    assert err > 0.0
    assert rep.max_frf_error == pytest.approx(err, rel=1e-9)
    np.testing.assert_allclose(rep.channel_max_abs_error, ch, rtol=1e-9, atol=1e-12 * np.max(ch))
    assert rep.relative_hinf_error == pytest.approx(rep.max_frf_error / rep.full_peak_gain, rel=1e-12)
    # Names and units of the inputs/outputs are preserved; reduced states are dimensionless coordinates.
    assert red.linear.inputs == full.linear.inputs and red.linear.outputs == full.linear.outputs
    assert red.linear.input_units == full.linear.input_units
    assert red.linear.output_units == full.linear.output_units
    np.testing.assert_array_equal(red.linear.y0, full.linear.y0)
    assert set(red.linear.state_units) == {"1"}
    prefix = "mode_" if rep.method == "modal" else "balanced_"
    assert red.linear.states == tuple(f"{prefix}{k}" for k in range(1, red.nx + 1))


@pytest.mark.parametrize("full_key, key", [("pilot", "pilot_balanced2"), ("loop", "loop_balanced4"),
                                           ("loop_delay", "loop_delay_balanced")])
def test_balanced_truncation_hsv_bound_and_balanced_gramians(roms, full_key, key):
    full, red = roms[full_key], roms[key]
    rep = red.reduction
    su, sy = rep.input_scale, rep.output_scale
    Bs, Cs = full.B * su[None, :], full.C / sy[:, None]
    # Gramians in complex modal coordinates have a closed form (Cauchy matrices), independent of the
    # Lyapunov solver and of the state balancing used by couplings.rom.  (A plain Lyapunov solve on
    # the unbalanced delayed loop, whose Pade coefficients reach 1e10, is off by tens of percent.)
    lam, V = np.linalg.eig(full.A)
    Bt, Ct = np.linalg.solve(V, Bs), Cs @ V
    P = -(Bt @ Bt.conj().T) / (lam[:, None] + lam.conj()[None, :])
    Q = -(Ct.conj().T @ Ct) / (lam.conj()[:, None] + lam[None, :])
    hsv_ref = np.sort(np.sqrt(np.abs(np.linalg.eigvals(P @ Q))))[::-1]
    hsv = rep.hankel_singular_values
    big = hsv_ref > 1e-6 * hsv_ref[0]
    np.testing.assert_allclose(hsv[big], hsv_ref[big], rtol=1e-6)
    r = red.nx
    assert rep.error_bound == pytest.approx(2.0 * np.sum(hsv[r:]), rel=1e-12)
    assert rep.max_frf_error <= rep.error_bound + 1e-12 * rep.full_peak_gain
    # (The lower bound sigma_{r+1} holds for the H-inf norm over all frequencies, not on the
    # 0.1-30 Hz grid, so it is not asserted.)
    # A truncated balanced realisation is balanced: both Gramians equal diag(hsv[:r]).
    Brs, Crs = red.B * su[None, :], red.C / sy[:, None]
    Pr = solve_continuous_lyapunov(red.A, -Brs @ Brs.T)
    Qr = solve_continuous_lyapunov(red.A.T, -Crs.T @ Crs)
    np.testing.assert_allclose(Pr, np.diag(hsv[:r]), rtol=0, atol=1e-6 * hsv[0])
    np.testing.assert_allclose(Qr, np.diag(hsv[:r]), rtol=0, atol=1e-6 * hsv[0])
    np.testing.assert_array_equal(red.D, full.D)


def test_balanced_auto_order_meets_tolerance(roms):
    rep = roms["loop_delay_balanced"].reduction
    hsv = rep.hankel_singular_values
    r = rep.order
    assert r < rep.full_order
    assert 2 * np.sum(hsv[r:]) <= 1e-2 * hsv[0]
    assert 2 * np.sum(hsv[r - 1:]) > 1e-2 * hsv[0]          # r is the smallest such order


def test_modal_truncation_band_residualisation_and_projection(roms):
    full, red = roms["loop"], roms["loop_modal"]
    rep = red.reduction
    kept = [m for m in rep.modes if m.kept]
    dropped = [m for m in rep.modes if not m.kept]
    assert all(0.5 <= m.frequency_hz <= 30.0 for m in kept)
    assert all(not (0.5 <= m.frequency_hz <= 30.0) for m in dropped)
    assert [round(m.frequency_hz, 3) for m in dropped] == [0.037]          # the heave subsidence mode
    assert red.nx == sum(m.n_states for m in kept) == full.nx - 1
    # Kept eigenvalues are exactly those of the full model.
    ev_full = np.linalg.eigvals(full.A)
    for ev in np.linalg.eigvals(red.A):
        assert np.min(np.abs(ev_full - ev)) <= 1e-9 * abs(ev)
    # Static gain preserved by the residualisation.
    dc_full = full.D - full.C @ np.linalg.solve(full.A, full.B)
    dc_red = red.D - red.C @ np.linalg.solve(red.A, red.B)
    np.testing.assert_allclose(dc_red, dc_full, rtol=1e-10, atol=1e-12 * np.max(np.abs(dc_full)))
    # Projection: at DC the physical state deviations are recovered exactly, x = T z + F u.
    x_dc = -np.linalg.solve(full.A, full.B)
    z_dc = -np.linalg.solve(red.A, red.B)
    np.testing.assert_allclose(rep.state_projection @ z_dc + rep.state_feedthrough, x_dc, rtol=1e-9,
                               atol=1e-10 * np.max(np.abs(x_dc)))


def test_modal_order_keeps_the_dominant_mode_and_residualize_options(roms):
    rep = roms["pilot_modal2"].reduction
    kept = [m for m in rep.modes if m.kept]
    assert len(kept) == 1 and kept[0].n_states == 2
    assert kept[0].peak_gain == max(m.peak_gain for m in rep.modes)
    fast = R.reduce_rom(roms["loop"], R.ReductionSettings("modal", residualize="fast"))
    none = R.reduce_rom(roms["loop"], R.ReductionSettings("modal", residualize="none"))
    # The only dropped mode is below the band, so 'fast' residualises nothing: the same as plain truncation.
    np.testing.assert_array_equal(fast.D, none.D)
    np.testing.assert_array_equal(none.D, roms["loop"].D)
    assert fast.reduction.max_frf_error < roms["loop_modal"].reduction.max_frf_error


@pytest.mark.parametrize("kwargs, message", [
    (dict(method="pod"), "method must be 'modal' or 'balanced'"),
    (dict(method="modal", order=0), "order must be an integer >= 1"),
    (dict(method="modal", band_hz=(30.0, 0.5)), "0 <= f_min < f_max"),
    (dict(method="balanced", error_band_hz=(0.0, 30.0)), "error_band_hz must start above 0 Hz"),
    (dict(method="modal", residualize="some"), "residualize must be"),
])
def test_reduction_settings_reject_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        R.ReductionSettings(**kwargs)


def test_modal_errors_name_the_problem(roms):
    with pytest.raises(ValueError, match="no mode has a natural frequency in the band 40.0-50.0 Hz"):
        R.reduce_rom(roms["pilot"], R.ReductionSettings("modal", band_hz=(40.0, 50.0)))
    with pytest.raises(ValueError, match="cannot be reached by whole modes"):
        R.reduce_rom(roms["pilot"], R.ReductionSettings("modal", order=3))
    with pytest.raises(ValueError, match="already reduced"):
        R.reduce_rom(roms["pilot_modal2"], R.ReductionSettings("modal"))


# ----------------------------------------------------------------------------
# exports: mat / json / csv
# ----------------------------------------------------------------------------
ROUND_TRIP_KEYS = ("pilot", "vehicle", "loop_delay", "pilot_balanced2", "loop_modal")


@pytest.mark.parametrize("key", ROUND_TRIP_KEYS)
@pytest.mark.parametrize("fmt", ["mat", "json"])
def test_mat_and_json_round_trip(roms, tmp_path, key, fmt):
    rom = roms[key]
    path = R.export_rom(rom, tmp_path / f"rom.{fmt}")
    back = (R.read_mat if fmt == "mat" else R.read_json)(path)
    _assert_same_model(back, rom)
    if rom.reduction is not None:
        assert back.metadata["reduction"]["order"] == rom.reduction.order
        assert back.metadata["reduction"]["max_frf_error"] == rom.reduction.max_frf_error


def test_mat_layout_is_matlab_friendly(roms, tmp_path):
    rom = roms["pilot_balanced2"]
    m = loadmat(str(R.write_mat(rom, tmp_path / "r.mat")), squeeze_me=False)
    for name in ("A", "B", "C", "D"):
        assert m[name].dtype == np.float64 and m[name].shape == getattr(rom, name).shape
    for name, n in (("state_names", rom.nx), ("input_names", rom.nu), ("output_units", rom.ny)):
        assert m[name].dtype == object and m[name].shape == (n, 1)          # n x 1 cellstr
    assert [str(c[0]) for c in m["input_names"][:, 0]] == list(rom.linear.inputs)
    assert m["y0"].shape == (rom.ny, 1)
    np.testing.assert_array_equal(m["state_projection"], rom.reduction.state_projection)
    assert m["hankel_singular_values"].shape == (4, 1)
    assert str(m["schema_version"][0]) == R.SCHEMA_VERSION
    meta = json.loads(str(m["metadata_json"][0]))
    assert meta["reduction"]["method"] == "balanced"


def test_json_has_schema_version_and_units(roms, tmp_path):
    data = json.loads(R.write_json(roms["vehicle"], tmp_path / "v.json").read_text())
    assert data["schema_version"] == R.SCHEMA_VERSION
    assert [s["unit"] for s in data["outputs"]] == ["m/s2", "m/s", "rad", "1", "N"]
    with pytest.raises(ValueError, match="schema_version must be"):
        R.rom_from_dict({**data, "schema_version": "0"})


@pytest.mark.parametrize("key", ["pilot", "loop_delay", "pilot_balanced2"])
def test_frf_csv_round_trip_and_header(roms, tmp_path, key):
    rom = roms[key]
    path = R.write_frf_csv(rom, tmp_path / "frf.csv")
    freq, Hc, outs, ins, units = R.read_frf_csv(path)
    np.testing.assert_array_equal(freq, np.geomspace(*R.DEFAULT_CSV_GRID[:2], R.DEFAULT_CSV_GRID[2]))
    assert outs == rom.linear.outputs and ins == rom.linear.inputs
    ref = rom.frequency_response(freq)
    for i in range(rom.ny):
        for j in range(rom.nu):
            scale = np.max(np.abs(ref[:, i, j]))
            np.testing.assert_allclose(Hc[:, i, j], ref[:, i, j], rtol=1e-12, atol=1e-12 * scale)
    # Independent read of the raw columns: abs exact, dB = 20 log10(abs), units in the header.
    with open(path, newline="") as fh:
        rows = list(csv.reader(ln for ln in fh if not ln.startswith("#")))
    header = rows[0]
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    o, i = rom.linear.outputs[1], rom.linear.inputs[0]
    uo, ui = rom.linear.output_units[1], rom.linear.input_units[0]
    k = header.index(f"{o}/{i} abs [{uo}/{ui if re.fullmatch(r'[A-Za-z0-9]+', ui) else f'({ui})'}]")
    assert header[k + 1] == f"{o}/{i} dB [dB]" and header[k + 2] == f"{o}/{i} phase [deg]"
    np.testing.assert_array_equal(data[:, k], np.abs(ref[:, 1, 0]))
    np.testing.assert_allclose(data[:, k + 1], 20 * np.log10(np.abs(ref[:, 1, 0])), rtol=1e-12)
    assert header[0] == "frequency [Hz]"
    if key == "pilot":
        assert "collective_delta/floor_accel_z abs [rad/(m/s2)]" in header
        assert "grip_force/control_torque abs [N/(N.m)]" in header
    if key == "loop_delay":
        assert "collective_delta/blade_pitch_excitation abs [rad/rad]" in header


# ----------------------------------------------------------------------------
# exports: Modelica (parsed here; not run in OpenModelica)
# ----------------------------------------------------------------------------
_TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<comment>//[^\n]*|/\*.*?\*/)
  | (?P<string>"(?:[^"\\]|\\.)*")
  | (?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)
  | (?P<op>[-+*/^=;,()\[\]{}:<>])
""", re.S | re.X)


def _tokenize(text):
    tokens, pos = [], 0
    while pos < len(text):
        mt = _TOKEN.match(text, pos)
        assert mt is not None, f"unexpected character {text[pos]!r} at offset {pos}"
        kind = mt.lastgroup
        if kind not in ("ws", "comment"):
            tokens.append((kind, mt.group()))
        pos = mt.end()
    return tokens


def _statements(tokens):
    """Split at ';' outside brackets; checks that (), [], {} are balanced."""
    pairs = {")": "(", "]": "[", "}": "{"}
    stack, out, cur = [], [], []
    for kind, val in tokens:
        if kind == "op" and val in "([{":
            stack.append(val)
        elif kind == "op" and val in ")]}":
            assert stack and stack[-1] == pairs[val], f"unbalanced '{val}'"
            stack.pop()
        if kind == "op" and val == ";" and not stack:
            out.append(cur)
            cur = []
        else:
            cur.append((kind, val))
    assert not stack, f"unclosed {stack}"
    assert not cur, "text after the last ';'"
    return out


def _number(tokens, k):
    sign = 1.0
    if tokens[k] == ("op", "-"):
        sign, k = -1.0, k + 1
    assert tokens[k][0] == "number", tokens[k]
    return sign * float(tokens[k][1]), k + 1


def _matrix_literal(tokens):
    assert tokens[0] == ("op", "[") and tokens[-1] == ("op", "]")
    rows, row, k = [], [], 1
    while k < len(tokens) - 1:
        v, k = _number(tokens, k)
        row.append(v)
        sep = tokens[k]
        if sep == ("op", ";") or k == len(tokens) - 1:
            rows.append(row)
            row = []
        k += 1 if sep in (("op", ","), ("op", ";")) else 0
    if row:
        rows.append(row)
    assert len({len(r) for r in rows}) == 1, "ragged matrix"
    return np.array(rows)


def _vector_literal(tokens):
    assert tokens[0] == ("op", "{") and tokens[-1] == ("op", "}")
    vals, k = [], 1
    while k < len(tokens) - 1:
        v, k = _number(tokens, k)
        vals.append(v)
        if tokens[k] == ("op", ","):
            k += 1
    return np.array(vals)


def _parse_modelica(text):
    toks = _tokenize(text)
    assert toks[0] == ("name", "model")
    name = toks[1][1]
    assert toks[-3:] == [("name", "end"), ("name", name), ("op", ";")]
    stmts = _statements(toks)
    assert stmts[-1] == [("name", "end"), ("name", name)]
    body = stmts[:-1]
    first = body[0]
    assert first[:2] == [("name", "model"), ("name", name)] and first[2][0] == "string"
    body[0] = first[3:]
    params, inputs, outputs, component, equations, annotation = {}, [], [], None, [], None
    section = "declarations"
    for st in body:
        if st and st[0] == ("name", "equation"):
            section, st = "equations", st[1:]
        if section == "equations":
            if st[0] == ("name", "annotation"):
                annotation = st
            else:
                equations.append([v for _, v in st])
            continue
        head = st[0][1]
        if head == "parameter":
            assert st[1] == ("name", "Real")
            pname = st[2][1]
            k = 3
            dims = []
            assert st[k] == ("op", "[")
            k += 1
            while st[k] != ("op", "]"):
                if st[k][0] == "number":
                    dims.append(int(st[k][1]))
                k += 1
            k += 1
            assert st[k] == ("op", "="), st[k]
            k += 1
            opener = st[k][1]
            closer = {"[": "]", "{": "}"}[opener]
            depth, end = 0, k
            for end in range(k, len(st)):
                if st[end][1] == opener:
                    depth += 1
                elif st[end][1] == closer:
                    depth -= 1
                    if depth == 0:
                        break
            lit = st[k:end + 1]
            value = _matrix_literal(lit) if opener == "[" else _vector_literal(lit)
            assert list(value.shape) == dims, f"{pname}: declared {dims}, literal {value.shape}"
            params[pname] = value
        elif head in ("Modelica.Blocks.Interfaces.RealInput", "Modelica.Blocks.Interfaces.RealOutput"):
            cname = st[1][1]
            assert st[2:6] == [("op", "("), ("name", "unit"), ("op", "="), st[5]] and st[5][0] == "string"
            assert st[6] == ("op", ")")
            unit = st[5][1][1:-1]
            (inputs if head.endswith("RealInput") else outputs).append((cname, unit))
        elif head == "Modelica.Blocks.Continuous.StateSpace":
            component = (st[1][1], [v for _, v in st])
        else:
            raise AssertionError(f"unexpected declaration starting with {head!r}")
    return dict(name=name, params=params, inputs=inputs, outputs=outputs, component=component,
                equations=equations, annotation=annotation)


@pytest.mark.parametrize("key", ["pilot", "vehicle", "loop_delay", "pilot_balanced2"])
def test_modelica_export_parses_and_matches(roms, tmp_path, key):
    rom = roms[key]
    path = R.write_modelica(rom, tmp_path / f"{rom.model_identifier}.mo")
    mo = _parse_modelica(path.read_text(encoding="utf-8"))
    assert mo["name"] == rom.model_identifier
    for pname in ("A", "B", "C", "D"):
        ref = getattr(rom, pname)
        assert mo["params"][pname].shape == ref.shape
        np.testing.assert_allclose(mo["params"][pname], ref, rtol=1e-12, atol=0)
    np.testing.assert_allclose(mo["params"]["u0"], rom.linear.u0, rtol=1e-12, atol=0)
    np.testing.assert_allclose(mo["params"]["y0"], rom.linear.y0, rtol=1e-12, atol=0)
    assert mo["inputs"] == list(zip(rom.linear.inputs, rom.linear.input_units))
    assert mo["outputs"] == list(zip(rom.linear.outputs, rom.linear.output_units))
    cname, ctoks = mo["component"]
    text = " ".join(ctoks)
    for mod in ("A = A", "B = B", "C = C", "D = D", "initType = Modelica.Blocks.Types.Init.InitialState",
                f"x_start = zeros ( {rom.nx} )"):
        assert mod in text, mod
    # Every connector connected exactly once, at its own index of the StateSpace block.
    used_u, used_y = {}, {}
    for eq in mo["equations"]:
        if eq[0] == f"{cname}.u":
            assert eq[1] == "[" and eq[3:5] == ["]", "="] and eq[6:] == ["-", "u0", "[", eq[2], "]"], eq
            used_u.setdefault(eq[5], []).append(int(eq[2]))
        else:
            assert eq[1:5] == ["=", "y0", "[", eq[4]] and eq[5:] == ["]", "+", f"{cname}.y", "[", eq[4], "]"], eq
            used_y.setdefault(eq[0], []).append(int(eq[4]))
    assert used_u == {n: [j + 1] for j, n in enumerate(rom.linear.inputs)}
    assert used_y == {n: [i + 1] for i, n in enumerate(rom.linear.outputs)}
    ann = " ".join(v for _, v in mo["annotation"])
    assert "Documentation" in ann and "not compiled or simulated in OpenModelica" in ann


def test_modelica_rejects_bad_identifiers(roms):
    rom = R.pilot_rom(model_identifier="end")
    with pytest.raises(ValueError, match="not a valid Modelica identifier"):
        R.modelica_text(rom)


# ----------------------------------------------------------------------------
# native C FMU
# ----------------------------------------------------------------------------
FMU_KEYS = ("pilot", "vehicle", "loop", "loop_delay", "pilot_balanced2")


@pytest.fixture(scope="module")
def c_fmus(roms, tmp_path_factory):
    d = tmp_path_factory.mktemp("rom_fmus")
    with warnings.catch_warnings():
        warnings.simplefilter("error")            # compiler diagnostics are CompilerWarning -> fail
        return {k: R.write_fmu(roms[k], d / f"{k}.fmu") for k in FMU_KEYS}


@pytest.fixture(scope="module")
def python_fmus(tmp_path_factory):
    from couplings.cosim.build import build_fmus
    return build_fmus(tmp_path_factory.mktemp("py_fmus"))


def _inputs(rom, n=N_STEPS, seed=7):
    """Piecewise-constant inputs on the grid: a few steps and a sine, per-input amplitude."""
    t = np.arange(n) * H
    cols = []
    for j, name in enumerate(rom.linear.inputs):
        a = AMPLITUDE[name]
        sig = a * (np.where(t >= 0.05 * (j + 1), 1.0, 0.0) + 0.5 * np.sin(2 * np.pi * (2.0 + j) * t))
        cols.append(rom.linear.u0[j] + sig)
    return np.column_stack(cols)


def _zoh_reference(rom, U):
    """Exact ZOH response: rows = y after init (u_0) and after each step n (inputs u_n held)."""
    lin = rom.linear
    n, m = rom.nx, rom.nu
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = lin.A, lin.B
    E = expm(M * H)
    Phi, Gam = E[:n, :n], E[:n, n:]
    x = np.zeros(n)
    out = [lin.y0 + lin.D @ (U[0] - lin.u0)]
    for u in U:
        du = u - lin.u0
        x = Phi @ x + Gam @ du
        out.append(lin.y0 + lin.C @ x + lin.D @ du)
    return np.array(out)


@needs_gcc
@pytest.mark.parametrize("key", FMU_KEYS)
def test_c_fmu_validates_and_matches_zoh_in_fmpy(roms, c_fmus, key):
    from fmpy.validation import validate_fmu
    from fmi_helpers import Fmu
    rom, path = roms[key], c_fmus[key]
    assert validate_fmu(str(path)) == []
    U = _inputs(rom)
    ref = _zoh_reference(rom, U)
    fmu = Fmu(path, start={rom.linear.inputs[k]: U[0, k] for k in range(rom.nu)})
    got = [fmu.get(*rom.linear.outputs)]
    vin = [fmu.vr[n] for n in rom.linear.inputs]
    for k, u in enumerate(U):
        fmu.slave.setReal(vin, list(u))
        fmu.slave.doStep(k * H, H)
        got.append(fmu.get(*rom.linear.outputs))
    fmu.close()
    got = np.array(got)
    assert np.max(np.abs(ref - rom.linear.y0)) > 1e-3         # the run is not trivially at trim
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6)


@needs_gcc
@pytest.mark.parametrize("key", ["pilot", "loop_delay", "pilot_balanced2"])
def test_c_fmu_runs_in_python_free_c_host(roms, c_fmus, tmp_path, key):
    from couplings.check.c_host import run_in_c_host
    rom, path = roms[key], c_fmus[key]
    U = _inputs(rom)
    csv_path = tmp_path / "inputs.csv"
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", *rom.linear.inputs])
        for k, u in enumerate(U):
            w.writerow([repr(k * H)] + [repr(float(v)) for v in u])
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    res = run_in_c_host(path, stop_time=N_STEPS * H, step=H, inputs=csv_path, outputs=list(rom.linear.outputs),
                        env=env, abuse=True)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert res.problems == []
    assert res.python_loaded is False
    got = np.column_stack([res.table[n] for n in rom.linear.outputs])
    np.testing.assert_allclose(got, _zoh_reference(rom, U), rtol=0, atol=1e-6)


def _io_variables(path):
    from fmpy import read_model_description
    md = read_model_description(str(path))
    return [(v.name, v.causality, v.variability, v.type, v.unit, v.start)
            for v in md.modelVariables if v.causality in ("input", "output")]


@needs_gcc
@pytest.mark.parametrize("key, pyname", [("pilot", "PilotBiomechanics"), ("vehicle", "HeaveConingVehicle")])
def test_c_rom_fmu_has_the_python_fmu_interface(c_fmus, python_fmus, key, pyname):
    c_vars = _io_variables(c_fmus[key])
    py_vars = _io_variables(python_fmus[pyname])
    assert c_vars == py_vars
    from fmpy import read_model_description
    md = read_model_description(str(c_fmus[key]))
    assert md.coSimulation.modelIdentifier == f"{pyname}Rom"


@needs_gcc
def test_c_rom_fmu_matches_pythonfmu_pilot_in_linear_mode(roms, c_fmus, python_fmus):
    """The C ROM replaces PilotBiomechanics.fmu (linear mode): same outputs incl. trim offsets."""
    from fmi_helpers import Fmu
    rom = roms["pilot"]
    U = _inputs(rom, n=500)
    a = Fmu(c_fmus["pilot"])
    b = Fmu(python_fmus["PilotBiomechanics"], start={"linear": True, "max_internal_step": 1e-4})
    outs = rom.linear.outputs
    np.testing.assert_allclose(a.get(*outs), b.get(*outs), rtol=1e-12, atol=1e-12)   # trim, incl. y0 offsets
    va, vb = [a.vr[n] for n in rom.linear.inputs], [b.vr[n] for n in rom.linear.inputs]
    worst = 0.0
    for k, u in enumerate(U):
        a.slave.setReal(va, list(u))
        b.slave.setReal(vb, list(u))
        a.slave.doStep(k * H, H)
        b.slave.doStep(k * H, H)
        worst = max(worst, float(np.max(np.abs(np.array(a.get(*outs)) - np.array(b.get(*outs))))))
    a.close()
    b.close()
    assert worst <= 1e-8


# ----------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------
def test_cli_defaults_export_the_pilot(tmp_path, capsys):
    from couplings.cli import main
    out = tmp_path / "p.json"
    assert main(["export-rom", "--format", "json", "--out", str(out)]) == 0
    _assert_same_model(R.read_json(out), R.pilot_rom())
    assert "written" in capsys.readouterr().out


def test_cli_loop_reduced_mat(tmp_path, capsys):
    from couplings.cli import main
    out = tmp_path / "loop.mat"
    argv = ["export-rom", "--loop", "--pilot", "2dof", "--pilot-preset", "aresi-10pct", "--vehicle", "puma",
            "--gearing", "0.25", "--reduce", "balanced", "--order", "4", "--format", "mat", "--out", str(out)]
    assert main(argv) == 0
    back = R.read_mat(out)
    ref = R.reduce_rom(R.loop_rom(BounceStudy(gearing=0.25)), R.ReductionSettings("balanced", order=4))
    _assert_same_model(back, ref)
    assert back.metadata["study"]["gearing"] == 0.25
    assert "relative H-inf error estimate" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--gearing", "0.3", "--format", "json"], "--gearing and --outputs apply to the closed loop"),
    (["--reduce", "modal", "--band", "30,0.5", "--format", "json"], "0 <= f_min < f_max"),
    (["--band", "0.5,30", "--format", "json"], "need --reduce"),
    (["--format", "mo", "--freq", "0.1,30,10"], "--freq applies to --format csv only"),
    (["--out", "x.txt"], "cannot infer the format"),
    (["--pilot", "2dof", "--vehicle", "puma", "--format", "json"], "give --loop"),
    (["--loop", "--gearing", "-1", "--format", "json"], "argument --gearing: must be a finite number > 0 rad/rad, got -1"),
])
def test_cli_bad_input_is_one_clear_line(tmp_path, capsys, argv, message):
    from couplings.cli import main
    if "--out" not in argv:
        argv = argv + ["--out", str(tmp_path / "x.json")]
    assert main(["export-rom", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


# ----------------------------------------------------------------------------
# balanced truncation: the library implementation reproduces the hand-written one
# ----------------------------------------------------------------------------
BALANCED_REFERENCE = os.path.join(os.path.dirname(__file__), "data", "balanced_reference.json")


@pytest.mark.parametrize("key", ["pilot_order2", "loop_order4", "loop_delay_tol1e-2"])
def test_balanced_truncation_equals_pre_slycot_numbers(key):
    """HSVs, order and reduced frequency response equal those of the 0.1.0 square-root implementation.

    ``tests/data/balanced_reference.json`` was written by that implementation (SciPy Lyapunov
    solves after ``matrix_balance``, SVD of the Gramian factors) before it was replaced by
    python-control's ``hsvd`` and SLICOT's ``AB09AX``; the state coordinates may differ, the
    transfer function and the Hankel singular values may not (1e-9 relative).
    """
    import control
    with open(BALANCED_REFERENCE) as fh:
        ref = json.load(fh)
    case = ref["cases"][key]
    full = {"pilot_order2": lambda: R.pilot_rom(),
            "loop_order4": lambda: R.loop_rom(BounceStudy(gearing=GEARING)),
            "loop_delay_tol1e-2": lambda: R.loop_rom(DELAY_STUDY)}[key]()
    red = R.reduce_rom(full, R.ReductionSettings("balanced", **case["settings"]))
    rep = red.reduction
    assert red.nx == case["order"]
    hsv_old = np.array(case["hankel_singular_values"])
    np.testing.assert_allclose(rep.hankel_singular_values, hsv_old, rtol=1e-9, atol=0)
    assert rep.error_bound == pytest.approx(case["error_bound"], rel=1e-9)
    freq = np.array(ref["freq_hz"])
    g_old = np.array(case["frf_re"]) + 1j * np.array(case["frf_im"])
    g_new = R.frequency_response(red.A, red.B, red.C, red.D, freq)
    np.testing.assert_allclose(g_new, g_old, rtol=0, atol=1e-9 * np.max(np.abs(g_old)))
    # python-control's balred on the same io-scaled system gives the same transfer function.
    su, sy = rep.input_scale, rep.output_scale
    scaled = control.ss(full.A, full.B * su[None, :], full.C / sy[:, None], full.D * su[None, :] / sy[:, None])
    g_balred = np.moveaxis(np.asarray(control.balred(scaled, red.nx, method="truncate")(
        2j * np.pi * freq, squeeze=False)), -1, 0) * sy[None, :, None] / su[None, None, :]
    np.testing.assert_allclose(g_balred, g_old, rtol=0, atol=1e-9 * np.max(np.abs(g_old)))


@needs_gcc
@pytest.mark.parametrize("fmi_version", ["2", "3"])
def test_upper_body_rom_exports_as_an_fmu_that_steps_like_its_linear_model(tmp_path, fmi_version):
    """``export-rom --pilot upper-body --format fmu`` (the modal states are dimensionless, unit '1';
    their '-' was refused by the unit table): the FMU's step response equals the ROM's exact one."""
    from fmpy import read_model_description, simulate_fmu
    from couplings.analysis.limbs_pilot import upper_body_pilot_linear
    from couplings.cli import main
    out = tmp_path / f"UpperBody{fmi_version}.fmu"
    assert main(["export-rom", "--pilot", "upper-body", "--format", "fmu", "--fmi-version", fmi_version,
                 "--out", str(out)]) == 0
    md = read_model_description(str(out))
    states = [v for v in md.modelVariables if v.name.startswith("x") or "ROM state" in (v.description or "")]
    assert states and all((v.unit or getattr(v.declaredType, "unit", None)) == "1" for v in states)
    lin = upper_body_pilot_linear()
    a_z, t_end = 0.5, 0.4
    res = simulate_fmu(str(out), stop_time=t_end, output_interval=1e-3, start_values={"floor_accel_z": a_z},
                       output=["collective_delta"])
    k = lin.outputs.index("collective_delta")
    n = lin.A.shape[0]
    # exact step response: x(t) = int_0^t e^{A s} ds B u = [expm of the augmented matrix]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = lin.A, lin.B[:, 0] * a_z
    x = expm(aug * t_end)[:n, n]
    expected = lin.y0[k] + lin.C[k] @ x + lin.D[k, 0] * a_z
    assert res["collective_delta"][-1] == pytest.approx(expected, rel=1e-6, abs=1e-9)
