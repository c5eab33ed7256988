"""Budgets of the fuzzers: a small fixed one in CI, a long one under ``make fuzz``.

Every fuzz test takes its settings from :func:`fuzz_settings`, which scales the test's own
CI example count by the profile chosen with ``HYPOTHESIS_PROFILE``:

- ``ci`` (the default): derandomized (the same examples on every run, so CI is
  reproducible), no example database, no deadline; the whole of ``tests/fuzz`` in well
  under a minute.
- ``fuzz`` (``make fuzz``): random examples, ``FUZZ_SCALE`` times more of them (default
  50), failures kept in Hypothesis's example database and replayed first next time.

The profiles are applied to the fuzz tests only, so the other Hypothesis tests of the
suite keep their own settings.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
if PROFILE not in ("ci", "fuzz"):
    raise RuntimeError(f"HYPOTHESIS_PROFILE={PROFILE!r}: the fuzz tests know 'ci' and 'fuzz'")
SCALE = 1 if PROFILE == "ci" else max(1, int(os.environ.get("FUZZ_SCALE", "50")))

_COMMON = dict(
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
CI = settings(derandomize=True, database=None, print_blob=True, **_COMMON)
LONG = settings(derandomize=False, print_blob=True, **_COMMON)


def fuzz_settings(ci_examples: int) -> settings:
    """Settings of one fuzz test: ``ci_examples`` in CI, ``SCALE`` times more otherwise."""
    parent = CI if PROFILE == "ci" else LONG
    return settings(parent, max_examples=ci_examples * SCALE)
