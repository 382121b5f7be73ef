"""What several benchmarks under tools/ share: timing cases in alternation, driving an
environment through given actions, printing a profile, writing a JSON result atomically.

Not a script: the tools import it (``sys.path`` gets tools/ first, so that it is found when a
tool runs as ``python tools/NAME.py`` and when a test loads it with runpy)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable


def alternated(
    cases: dict,
    rounds: int,
    *,
    calls: int = 1,
    clock: Callable[[], float] = time.perf_counter,
    setup: Callable | None = None,
) -> dict:
    """Seconds per call of each case, ``rounds`` times, the cases in turn within a round (so
    that a change in the machine's load hits them all alike): {name: [one figure a round]}.
    Each figure times ``calls`` calls of the case by ``clock``; ``setup(name)``, when given,
    runs untimed right before each."""
    times = {name: [] for name in cases}
    for _ in range(rounds):
        for name, fn in cases.items():
            if setup is not None:
                setup(name)
            t0 = clock()
            for _ in range(calls):
                fn()
            times[name].append((clock() - t0) / calls)
    return times


def drive(env, actions: Iterable[int]) -> int:
    """Steps ``env`` through ``actions``, resetting it whenever an episode ends; returns the
    episodes it reset into."""
    episodes = 0
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
            episodes += 1
    return episodes


def profile_text(fn: Callable[[], None], lines: int) -> str:
    """cProfile's table of one call of ``fn``: the ``lines`` functions with the most time of
    their own."""
    import cProfile
    import io
    import pstats

    prof = cProfile.Profile()
    prof.runcall(fn)
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(lines)
    return out.getvalue()


def write_json(path, obj) -> None:
    """``obj`` as indented JSON at ``path``, written atomically."""
    from hsr._io import atomic_write

    def write(tmp: str) -> None:
        with open(tmp, "w") as f:
            f.write(json.dumps(obj, indent=2))

    atomic_write(path, write)
