"""The numeric core reproduces the reference traces recorded from the code before the compiled
kernels (bench/trace.py, tests/data/trace_reference.npz) to 1e-9: Ch. 6 (PID, High), Ch. 7 (rudder
allocation, α_max = 32°) and the training sea."""
import importlib.util
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# loaded by path: "trace" is also a standard-library module
_spec = importlib.util.spec_from_file_location("bench_trace", ROOT / "bench" / "trace.py")
_trace = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_trace)

REF = ROOT / "tests" / "data" / "trace_reference.npz"


def test_traces_match_reference():
    ref = dict(np.load(REF))
    assert set(ref) == set(_trace.CASES)
    err = _trace.compare(ref, _trace.record_all())
    assert all(len(v) > 500 for v in ref.values())
    for name, e in err.items():
        assert e <= 1e-9, f"{name}: max relative difference {e:.3g} from the reference trace"


def test_compare_detects_a_difference():
    # the comparison is not vacuous: one perturbed sample shows
    ref = dict(np.load(REF))
    bad = {k: v.copy() for k, v in ref.items()}
    bad["ch6_high"][700, 2] += 1e-6
    err = _trace.compare(ref, bad)
    assert err["ch6_high"] > 1e-9 and err["ch7_rudder32"] == 0.0
