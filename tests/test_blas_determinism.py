"""The cached reference equilibrium (every population member's Newton start) does not depend on the
BLAS thread count of the process that fills the cache: OpenBLAS's threaded kernels round differently,
and a population resumed in another process must give byte-identical results (issue 27)."""
from __future__ import annotations

import os
import subprocess
import sys

_CHILD = """
import sys
from threadpoolctl import threadpool_limits
from fmu_src.limbs.upper_body import torso_for
from fmu_src.body.posture import Posture, solve_posture
from fmu_src.body import torso
if sys.argv[1] == "one":
    with threadpool_limits(1):
        t = torso_for()
else:
    t = torso_for()
pose = solve_posture(10.0, True, torso._table5_ik_builder)
sys.stdout.write(t.deflection.tobytes().hex() + " " + repr(sorted(pose.items())))
"""


def _run(mode: str) -> str:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="2", OMP_NUM_THREADS="2")
    return subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True, text=True, check=True,
                          env=env).stdout


def test_reference_torso_and_posture_are_the_same_bits_with_one_or_two_blas_threads():
    one, two = _run("one"), _run("two")
    assert len(one) > 1000
    assert one == two
