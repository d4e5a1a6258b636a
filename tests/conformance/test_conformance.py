"""The conformance suite: every case on every registered backend, through the uniform run()."""

import numpy as np
import pytest

from snncompile import backends
from snncompile.ir.lint import verify
from tests.conformance.cases import CASES
from tests.conformance.exclusions import EXCLUDED

PAIRS = [(b, c) for b in backends.BACKENDS for c in CASES
         if (b, "integer" if c.integer else "float") not in EXCLUDED]


def test_every_backend_runs_cases_and_every_case_runs_somewhere():
    assert {b for b, _ in PAIRS} == set(backends.BACKENDS)
    assert {c.name for _, c in PAIRS} == {c.name for c in CASES}


@pytest.mark.parametrize("backend,case", PAIRS, ids=[f"{b}-{c.name}" for b, c in PAIRS])
def test_case(backend, case):
    graph = verify(case.build())
    result = backends.run(backend, graph, np.array([case.obs]), record=("spikes", "membranes"))
    assert result.outputs[0].tolist() == pytest.approx(list(case.outputs), abs=1e-7)
    for node, expected in case.spikes.items():
        assert result.spikes[node][:, 0, 0].tolist() == expected, node
    for node, expected in case.membranes.items():
        assert result.membranes[node][:, 0, 0].tolist() == expected, node


@pytest.mark.parametrize("kind", sorted({k for _, k in EXCLUDED}))
def test_excluded_pairs_fail_loudly_not_silently(kind):
    case = next(c for c in CASES if c.integer == (kind == "integer"))
    for backend in [b for b, k in EXCLUDED if k == kind]:
        with pytest.raises(Exception, match="integer graph"):
            backends.run(backend, verify(case.build()), np.array([case.obs]))
