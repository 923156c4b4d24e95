"""Every model's whole trajectory is the recorded one, bit for bit (tools/trace_models.py).

The digests in golden_traces.json were recorded before the physics refactor of issue 12 (and equal the
refactored code's). Compiled floating point depends on numba/LLVM, the CPU and libm, so on another
platform the test skips instead of comparing. After an intended change of behaviour, rewrite the file
with ``python tools/trace_models.py golden`` and say why in the commit.
"""

import json

import pytest

from tools import trace_models

GOLDEN = json.loads(trace_models.GOLDEN.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("model", sorted(GOLDEN["digests"]))
def test_trace_is_bit_identical_to_the_recorded_one(model):
    here = trace_models.fingerprint()
    if here != GOLDEN["fingerprint"]:
        diff = {
            k: (GOLDEN["fingerprint"].get(k), v) for k, v in here.items() if GOLDEN["fingerprint"].get(k) != v
        }
        pytest.skip(f"golden traces were recorded on another platform: {diff}")
    assert trace_models.digests(trace_models.record_all([model])) == {model: GOLDEN["digests"][model]}
