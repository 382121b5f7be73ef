"""Property-based fuzzing of the public Python API (hypothesis): every call ends in a valid
result or a documented exception (TypeError / ValueError naming the argument; RuntimeError for
calls out of order on NavEnv), never a crash. See docs/robustness.md.

Deterministic by default (``derandomize``), so CI runs the same examples every time and the
whole folder stays well under two minutes; ``HSR_FUZZ_EXAMPLES=N`` runs N examples per test
and ``HSR_FUZZ_RANDOM=1`` draws new ones (a failure prints the example to reproduce it).
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "hsr-fuzz",
    max_examples=int(os.environ.get("HSR_FUZZ_EXAMPLES", "60")),
    derandomize=os.environ.get("HSR_FUZZ_RANDOM", "0") != "1",
    deadline=None,  # a loaded CI machine must not turn slowness into failures
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
settings.load_profile("hsr-fuzz")
