"""Shared fixtures: the third-party test corpus of ``pilotfmu check`` (tests/fmus/corpus), built once per session."""
import importlib.util
from pathlib import Path

import pytest

_CORPUS = Path(__file__).resolve().parent / "fmus" / "corpus" / "corpus.py"


def load_corpus():
    """The corpus builder module (tests/fmus/corpus/corpus.py)."""
    spec = importlib.util.spec_from_file_location("pilotfmu_test_corpus", _CORPUS)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: name -> (builder, keyword arguments); each imitation's expected findings are in tests/test_check_corpus.py.
CORPUS = {
    "Lag2": ("build_lag2", {}),
    "Lag2Stop": ("build_lag2", {"stop_time": 0.6}),
    "Lag2Unguarded": ("build_lag2", {"unguarded": True}),
    "Lag2BadKind": ("build_lag2", {"malformed_dependencies_kind": True}),
    "Lag3": ("build_lag3", {}),
    "Lag3Stop": ("build_lag3", {"stop_time": 0.6}),
    "Lag3Unguarded": ("build_lag3", {"unguarded": True}),
    "Lag3FalseDeps": ("build_lag3", {"false_dependencies": True}),
    "Lag3Crash": ("build_lag3", {"crash_at": 0.5}),
    "Lag3ME": ("build_lag3", {"model_exchange_only": True}),
    "Lag3Shared": ("build_lag3", {"shared_state": True}),
    "Lag3FalseState": ("build_lag3", {"claims_state": True}),
    "StockPythonfmu": ("build_stock_pythonfmu", {}),
}


@pytest.fixture(scope="session")
def corpus_fmus(tmp_path_factory):
    """``{name: path}`` of every corpus FMU, compiled once per test session (with cross-check files)."""
    corpus = load_corpus()
    root = tmp_path_factory.mktemp("corpus")
    return {name: getattr(corpus, builder)(root / f"{name}.fmu", **kwargs)
            for name, (builder, kwargs) in CORPUS.items()}


@pytest.fixture(autouse=True)
def _fmpy_logger_stays_alive():
    """After each test, FMPy's one process-wide logger is the harness's never-freed one again
    (:func:`fmu_src.fmpy_logger.reassert`): a test that ran ``simulate_fmu(..., logger=f)`` or an
    ``FMU2Slave`` with callbacks of its own leaves FMPy's C logger pointing at a callback that is
    freed with it, and the next FMU that logs through FMPy's default callbacks, in a later test, would
    crash the test process (e.g. tests/test_bad_start_values.py right after tests/test_c_fmu.py)."""
    yield
    import sys
    if "fmpy.logging" in sys.modules:     # only when a test loaded FMPy's C logger
        from fmu_src.fmpy_logger import reassert
        reassert()
