"""Which cases of a parametrized test CI runs: the rest are marked slow (`make test-slow` runs them all).
CI keeps one or two cases per capability so the suite stays near its ~20-min budget (docs/BENCHMARKS.md)."""

import pytest


def ci_cases(values, ci):
    """`values` with every case not in `ci` marked slow; `ci` must name cases of `values`."""
    values = tuple(values)
    unknown = set(ci) - set(values)
    if unknown:
        raise ValueError(f"ci_cases: {sorted(unknown)} are not among the cases {values}")
    return [v if v in ci else pytest.param(v, marks=pytest.mark.slow) for v in values]
