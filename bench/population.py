"""Wall and CPU time of ``pilotfmu population --pilot upper-body --n 1000``, this tree against a baseline revision.

    python bench/population.py [--n 1000] [--repeats 2] [--baseline-rev bd13d24] [--workers 2]

Both commands run as a user runs them (the default local Dask cluster, chunks of 25) in subprocesses
of this interpreter, alternated ``--repeats`` times (a shared machine's load drifts), the best wall
time of each kept.  CPU is user + system of the command and its worker processes
(``RUSAGE_CHILDREN``).  The baseline is ``git archive`` of ``--baseline-rev`` (default ``bd13d24``,
the tree before the serial start was cut) run with ``PYTHONPATH`` on it.  The two runs must print
the same population (quantiles and safe gearings of ``summary.json`` equal to 1e-9 relative).

Target (issue 27): <= 15 s wall on an idle 2-core machine, CPU seconds stated.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE_REV = "bd13d24"
TARGET_WALL_S = 15.0
_CLI = "import sys\nfrom couplings.cli import main\nsys.argv[0] = 'pilotfmu'\nsys.exit(main())"


def _run(src: Path, out: Path, n: int, workers):
    """(wall s, CPU s, summary) of one population run of the tree at ``src``."""
    env = dict(os.environ, PYTHONPATH=str(src))
    cmd = [sys.executable, "-c", _CLI, "population", "--pilot", "upper-body", "--n", str(n),
           "--out", str(out), "--no-progress"] + (["--workers", str(workers)] if workers else [])
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=src, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"population at {src} failed ({proc.returncode}): {proc.stderr.strip()[-400:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads((out / "summary.json").read_text())


def _figures(summary: dict) -> dict:
    out = {f"q.{k}": v for k, v in summary["critical_gearing_quantiles"].items()}
    out.update({f"safe.{k}": v["empirical"] for k, v in summary["safe_gearing"].items()})
    out["n"] = summary["n_members"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog="example: python bench/population.py --n 1000 --repeats 2",
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000, help="population size (default 1000)")
    ap.add_argument("--repeats", type=int, default=2, help="alternated rounds, best wall kept (default 2)")
    ap.add_argument("--workers", type=int, default=None, help="local cluster workers (default: the command's, the CPU count)")
    ap.add_argument("--baseline-rev", default=BASELINE_REV,
                    help=f"git revision to compare with (default {BASELINE_REV}); 'none' skips it")
    a = ap.parse_args(argv)
    if a.n < 1 or a.repeats < 1 or (a.workers is not None and a.workers < 1):
        ap.error("--n, --repeats and --workers must be >= 1")
    with tempfile.TemporaryDirectory(prefix="pilotfmu-bench-pop-") as tmp:
        tmp = Path(tmp)
        trees = {"this tree": ROOT}
        if a.baseline_rev != "none":
            base = tmp / "base"
            base.mkdir()
            archive = tmp / "src.tar"
            subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), a.baseline_rev,
                            "couplings", "fmu_src"], check=True)
            with tarfile.open(archive) as tf:
                tf.extractall(base, filter="data")
            trees = {f"baseline {a.baseline_rev}": base, **trees}
        best = {}
        for r in range(a.repeats):
            for name, src in trees.items():
                wall, cpu, summary = _run(src, tmp / f"out-{r}-{name.split()[0]}", a.n, a.workers)
                print(f"  round {r + 1}, {name}: {wall:.2f} s wall, {cpu:.2f} s CPU", flush=True)
                if name not in best or wall < best[name][0]:
                    best[name] = (wall, cpu, summary)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"pilotfmu population --pilot upper-body --n {a.n} (local cluster, {a.workers or os.cpu_count()} workers; "
          f"best of {a.repeats}; load average at the end {load:.2f})")
    for name, (wall, cpu, summary) in best.items():
        print(f"  {name:22s} {wall:6.2f} s wall  {cpu:6.2f} s CPU  ({summary['n_members']} pilots with a G_crit)")
    wall, cpu, summary = best["this tree"]
    same = True
    if len(best) == 2:
        bw, bc, bs = best[f"baseline {a.baseline_rev}"]
        fa, fb = _figures(summary), _figures(bs)
        same = all(abs(fa[k] - fb[k]) <= 1e-9 * max(1.0, abs(fb[k])) for k in fb)
        print(f"  ratio: {bw / wall:.2f}x wall, {bc / cpu:.2f}x CPU; same population figures: {same}")
    print(f"  target <= {TARGET_WALL_S:g} s wall on an idle 2-core machine: "
          f"{'met' if wall <= TARGET_WALL_S else 'NOT met'} ({wall:.2f} s)")
    return 0 if same and wall <= TARGET_WALL_S else 1


if __name__ == "__main__":
    raise SystemExit(main())
