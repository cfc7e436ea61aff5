"""Refactors keep results bit-identical on the CPU: every shipped scene (and the feature
variants of ``state_digests.cases``) reproduces the recorded digest of its particle state."""

import json

import pytest
import state_digests

RECORD = json.loads(state_digests.RECORD.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(state_digests.cases()))
def test_state_digest_unchanged(name):
    if state_digests.machine() != RECORD["machine"]:
        pytest.skip(f"digests recorded on {RECORD['machine']!r}, this CPU is {state_digests.machine()!r}")
    data = state_digests.cases()[name]
    assert state_digests.digest(data, frames=RECORD["frames"]) == RECORD["digests"][name]
