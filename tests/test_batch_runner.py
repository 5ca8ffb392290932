"""Studies at scale (issue 27): up-front refusal, bounded memory, progress with an ETA, Ctrl-C and --resume."""
import csv
import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pytest

from couplings.analysis.study import BounceStudy
from couplings.batch import outofcore
from couplings.batch import runner as rn
from couplings.batch import sweep as sw
from couplings.cli import main as cli_main

pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")


@pytest.mark.parametrize("argv", [
    ["sweep", "--vary", "gearing=0.1:1:1000000000"],
    ["sweep", "--vary", "gearing=0.1:1:100000", "--vary", "delay=0:0.1:100000"],
    ["population", "--n", "1000000000000"],
])
def test_huge_requests_are_refused_in_one_line_before_any_work(argv, tmp_path, capsys):
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert cli_main(argv + ["--out", str(out), "--scheduler", "serial"]) == 2
    assert time.perf_counter() - t0 < 5.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refused" in err[0] and "Traceback" not in err[0]
    assert "configurations" in err[0] or "pilots" in err[0] or "draws" in err[0]
    assert "B of output" in err[0] and "worker" in err[0]      # configurations, bytes and time
    assert not out.exists()


def test_long_request_needs_yes(tmp_path, capsys):
    args = ["sweep", "--vary", "delay=0:0.1:200000", "--scheduler", "serial", "--out", str(tmp_path / "o")]
    assert cli_main(args + ["--time-limit", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--yes" in err[0] and "200,000 configurations" in err[0]
    est = sw.sweep_estimate(sw.SweepSpec(base=BounceStudy(), vary=(sw.parse_vary("delay=0:0.1:200000"),)),
                            rn.RunSettings(scheduler="serial"))
    rn.check_request(est, rn.RunSettings(scheduler="serial", yes=True, time_limit_s=1.0))  # --yes: accepted


def test_out_of_core_order_statistics_equal_numpy():
    rng = np.random.default_rng(0)
    parts = [rng.lognormal(-1, 0.3, 997) for _ in range(7)] + [np.array([np.inf, np.nan, 0.3, 0.3, 0.3])]
    allv = np.concatenate(parts)
    fin = allv[np.isfinite(allv)]

    def chunks():
        return iter(parts)
    q = outofcore.quantiles(chunks, (0.01, 0.05, 0.5, 0.95, 0.99))
    for p, v in q.items():
        assert v == np.quantile(fin, p)                                  # exact, not binned
    srt = np.sort(fin)
    os_ = outofcore.order_statistics(chunks, [0, 1, 500, fin.size - 1], cap=50)  # forces refinement passes
    assert [os_[k] for k in (0, 1, 500, fin.size - 1)] == [srt[0], srt[1], srt[500], srt[-1]]
    grid = np.array([0.2, 0.3, 0.31, 10.0])
    np.testing.assert_array_equal(outofcore.count_below(chunks, grid),
                                  [np.sum(allv[~np.isnan(allv)] < g) for g in grid])
    sm = outofcore.smallest(chunks, 3)
    assert [v for _, v in sm] == srt[:3].tolist() and allv[sm[0][0]] == srt[0]


def _spec(n_delay):
    return sw.SweepSpec(base=BounceStudy(), vary=(sw.parse_vary(f"delay=0:0.1:{n_delay}"),
                                                  sw.parse_vary("actuator_tau=0:0.05:10")))


def test_peak_memory_does_not_grow_with_the_number_of_configurations(tmp_path, monkeypatch):
    """Streamed sweep (results.csv, summary out of core) of 10x and 40x the chunk size: same peak.

    The bound of docs/sweeps.md §3: M_0 + c b_c (+ the bounded column cache) with b_c ~ 15 kB for
    these 12-17-state loops; tracemalloc counts numpy's buffers."""
    monkeypatch.setattr(sw, "IN_MEMORY_MAX", 0)          # stream everything, however small
    chunk = 20
    settings = dict(scheduler="serial", chunk_size=chunk, progress=False)
    sw.write_outputs(sw.run_sweep(_spec(2), rn.RunSettings(out_dir=tmp_path / "warm", **settings)), tmp_path / "warm")
    peaks = {}
    for n_delay in (20, 80):           # 200 and 800 configurations: 10 and 40 chunks
        d = tmp_path / f"n{n_delay}"
        tracemalloc.start()
        res = sw.write_outputs(sw.run_sweep(_spec(n_delay), rn.RunSettings(out_dir=d, **settings)), d)
        peaks[n_delay] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        rows = list(csv.DictReader(open(d / "results.csv")))
        assert len(rows) == 10 * n_delay and not (d / "results.nc").exists()
        s = json.loads((d / "summary.json").read_text())
        g = np.array([float(r["critical_gearing"]) for r in rows])
        assert s["critical_gearing_min"] == g.min() and s["critical_gearing_percentiles"]["p50"] == np.median(g)
        assert res.store.n_chunks == n_delay // 2
    assert peaks[80] <= 1.25 * peaks[20] + 1e6, peaks
    assert peaks[80] <= chunk * 20e3 + 8e6, peaks            # M_0 + c b_c with b_c <= 20 kB


def test_progress_refreshes_at_least_every_two_seconds_with_an_eta():
    p = rn._Progress(total=100, initial=0, interval=0.5, prior_s=30.0)
    time.sleep(2.3)              # no chunk finishes for longer than 2 s
    p.update(40)
    time.sleep(1.2)
    p.close()
    t = [r[0] for r in p.refreshes]
    assert len(t) >= 6 and max(np.diff(t)) <= 2.0
    assert all(r[2] is not None for r in p.refreshes)              # an ETA from the first line on
    before = [r[2] for r in p.refreshes if r[1] == 0]
    assert before[0] == pytest.approx(30.0, abs=0.5) and before[-1] < before[0]   # a-priori estimate, counting down
    after = [r[2] for r in p.refreshes if r[1] == 40]
    assert after[0] == pytest.approx(1.5 * 2.3, rel=0.3)           # measured rate: 60 left at 40 per ~2.3 s


def test_a_failing_first_chunk_leaves_no_manifest(tmp_path):
    class Bad:
        def fingerprint(self):
            return "bad"

        def __call__(self, start, stop):
            raise ValueError("pilot: cannot be built")
    with pytest.raises(ValueError, match="cannot be built"):
        rn.run_chunks(Bad(), 10, rn.RunSettings(out_dir=tmp_path, scheduler="serial", chunk_size=5, progress=False))
    assert not (tmp_path / "chunks").exists()


def test_cli_unknown_upper_body_parameter_is_one_line_without_files(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli_main(["sweep", "--pilot", "upper-body", "--vary", "pilot.k_D=1:2:2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "subject.mass" in err[0] and "Traceback" not in err[0]
    assert not out.exists()


def _cli(args, **kw):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "couplings.cli"] + args, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def test_sigint_in_a_real_child_then_resume_gives_the_uninterrupted_result(tmp_path):
    args = ["sweep", "--vary", "delay=0:0.1:120", "--vary", "actuator_tau=0:0.05:10", "--scheduler", "serial",
            "--chunk-size", "20", "--no-progress", "--json"]
    out = tmp_path / "run"
    child = _cli(args + ["--out", str(out)])
    chunks = out / "chunks"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(chunks.glob("chunk_*.npz"))) < 3:
        time.sleep(0.05)
    assert child.poll() is None, "the run finished before it could be interrupted"
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=60)
    lines = err.strip().splitlines()
    assert child.returncode == 130, err
    assert len(lines) == 1 and "Traceback" not in err, err
    k = len(list(chunks.glob("chunk_*.npz")))
    assert lines[0] == f"pilotfmu sweep: interrupted after {k} of 60 chunks; rerun with --resume to continue"
    resumed = _cli(args + ["--out", str(out), "--resume"])
    r_out, r_err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, r_err
    ref_dir = tmp_path / "ref"
    ref = _cli(args + ["--out", str(ref_dir)])
    f_out, _ = ref.communicate(timeout=300)
    assert ref.returncode == 0
    assert (out / "results.csv").read_bytes() == (ref_dir / "results.csv").read_bytes()
    a, b = json.loads(r_out), json.loads(f_out)
    a.pop("files"), b.pop("files")
    assert a == b and a["n_configurations"] == 1200


def _interrupt_after_chunks(args, out, n_chunks_before):
    """Start ``pilotfmu ARGS --out OUT`` in a real child, send SIGINT once ``n_chunks_before`` chunk
    files exist; (stderr lines, chunk files on disk)."""
    child = _cli(args + ["--out", str(out)])
    chunks = out / "chunks"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(chunks.glob("chunk_*.npz"))) < n_chunks_before:
        if child.poll() is not None:
            break
        time.sleep(0.02)
    assert child.poll() is None, "the run finished before it could be interrupted: " + child.communicate()[1]
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 130, err
    assert "Traceback" not in err, err
    return err.strip().splitlines(), len(list(chunks.glob("chunk_*.npz")))


def test_sigint_in_a_population_child_then_resume_gives_the_uninterrupted_result(tmp_path, capsys):
    """Upper-body pilots (Newton warm starts carried within a chunk): a chunk's results depend on that
    chunk only, so the resumed run is byte-identical to an uninterrupted one."""
    args = ["population", "--pilot", "upper-body", "--n", "12", "--chunk-size", "2", "--scheduler", "serial",
            "--no-progress", "--json"]
    out = tmp_path / "run"
    lines, k = _interrupt_after_chunks(args, out, 2)
    assert lines == [f"pilotfmu population: interrupted after {k} of 6 chunks; rerun with --resume to continue"]
    assert 2 <= k < 6
    assert cli_main(args + ["--out", str(out), "--resume"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    ref_dir = tmp_path / "ref"
    assert cli_main(args + ["--out", str(ref_dir)]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert (out / "population.csv").read_bytes() == (ref_dir / "population.csv").read_bytes()
    for d in (resumed, ref):
        d.pop("files"), d.pop("wall_time_s")
    assert resumed == ref and ref["n_members"] + ref["n_excluded_undefined"] == 12


def test_sigint_in_a_sensitivity_child_then_resume_gives_the_uninterrupted_result(tmp_path, capsys):
    args = ["sensitivity", "--vary", "delay=0:0.1", "--vary", "actuator_tau=0:0.1", "--n", "128", "--no-worst-case",
            "--scheduler", "serial", "--chunk-size", "16", "--no-progress", "--json"]
    out = tmp_path / "run"
    lines, k = _interrupt_after_chunks(args, out, 3)
    assert lines == [f"pilotfmu sensitivity: interrupted after {k} of 32 chunks; rerun with --resume to continue"]
    assert 3 <= k < 32
    assert cli_main(args + ["--out", str(out), "--resume"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    ref_dir = tmp_path / "ref"
    assert cli_main(args + ["--out", str(ref_dir)]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert (out / "sobol.csv").read_bytes() == (ref_dir / "sobol.csv").read_bytes()
    resumed.pop("files"), ref.pop("files")
    assert resumed == ref and ref["sobol"]["n_evaluations"] == 512


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read()
    except OSError:
        return b""


def _python_children(pid):
    """Child processes of ``pid`` that run this interpreter on other arguments (Linux /proc): a
    probe, not a fork that has not exec'd yet (e.g. ctypes' ldconfig call during the imports)."""
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            kids = fh.read().split()
    except OSError:
        return []
    own = _cmdline(pid)
    found = []
    for k in kids:
        cmd = _cmdline(k)
        argv0 = cmd.split(b"\0")[0].decode()
        if cmd and cmd != own and os.path.realpath(argv0) == os.path.realpath(sys.executable):
            found.append(int(k))
    return found


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc to see the probe processes")
def test_sigint_in_check_is_one_line_and_exit_130(corpus_fmus):
    """Ctrl-C while ``check`` runs its first probe process: one line naming what was written, exit 130."""
    child = _cli(["check", str(corpus_fmus["Lag2"])])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and child.poll() is None and not _python_children(child.pid):
        time.sleep(0.02)       # inside the command once a probe runs (imports start e.g. ldconfig too)
    assert child.poll() is None, "check finished before it could be interrupted"
    child.send_signal(signal.SIGINT)
    out, err = child.communicate(timeout=60)
    assert child.returncode == 130, err
    assert err.splitlines() == ["pilotfmu check: interrupted; nothing was written"], err


class _Squares:
    """A picklable chunk task: x**2 of the configuration index."""

    def fingerprint(self):
        return ("squares",)

    def __call__(self, start, stop):
        return {"y": np.arange(start, stop, dtype=float) ** 2}


@pytest.mark.parametrize("scheduler, expected_calls", [("serial", 0), ("local", 1)])
def test_while_running_runs_once_beside_a_cluster_run_and_never_in_a_serial_one(scheduler, expected_calls):
    import threading
    calls = []
    done = threading.Event()

    def job():
        calls.append(threading.current_thread().name)
        done.set()
    settings = rn.RunSettings(chunk_size=2, scheduler=scheduler, workers=1, processes=False, progress=False,
                              while_running=job)
    out = rn.run_chunks(_Squares(), 7, settings)
    np.testing.assert_array_equal(out["y"], np.arange(7.0) ** 2)
    if expected_calls:
        assert done.wait(10.0)
    assert len(calls) == expected_calls
    assert all(name == "pilotfmu-while-running" for name in calls)


def test_a_failing_while_running_job_does_not_end_the_run():
    def job():
        raise RuntimeError("preloading failed")
    settings = rn.RunSettings(chunk_size=3, scheduler="local", workers=1, processes=False, progress=False,
                              while_running=job)
    np.testing.assert_array_equal(rn.run_chunks(_Squares(), 5, settings)["y"], np.arange(5.0) ** 2)


def test_while_running_must_be_callable():
    with pytest.raises(ValueError, match="while_running must be a callable"):
        rn.RunSettings(while_running="plots")


def test_plots_warm_up_is_a_no_op_once_a_plot_has_started(tmp_path, monkeypatch):
    from couplings.batch import plots
    import matplotlib.pyplot as plt
    monkeypatch.setattr(plots, "_PLOTTING", False)
    before = plt.get_fignums()           # an earlier test may have left one open
    plots.warm_up()                      # draws its throw-away figure, leaves no figure open
    assert plt.get_fignums() == before
    path = plots.gcrit_histogram(np.array([0.3, 0.35, 0.4]), tmp_path / "h.png", what="pilots", title="t")
    assert path.is_file() and plots._PLOTTING
    monkeypatch.setattr(plt, "subplots", lambda *a, **k: pytest.fail("warm_up drew after a plot started"))
    plots.warm_up()
