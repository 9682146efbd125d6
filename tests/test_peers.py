"""The peer finder of the tests: a missing peer skips on a developer's machine, fails in CI."""


import sys
from pathlib import Path

import pytest
from _pytest.outcomes import Failed, Skipped

from tests import _peers


def test_peers_are_found_beside_the_interpreter():
    assert _peers.executable(Path(sys.executable).name) == Path(sys.executable)
    assert _peers.module("json").__name__ == "json"


@pytest.mark.parametrize("ci", ["", "true"])
def test_a_missing_peer_skips_locally_and_fails_in_ci(monkeypatch, ci):
    monkeypatch.setenv("PATH", "")
    if ci:
        monkeypatch.setenv("CI", ci)
    else:
        monkeypatch.delenv("CI", raising=False)
    outcome = Failed if ci else Skipped
    # both outcomes caught, so a finder that skips under CI fails here (not skips silently)
    with pytest.raises((Failed, Skipped), match=r"not installed in this Python environment") \
            as missing_script:
        _peers.executable("no-such-peer.py")
    assert missing_script.type is outcome
    with pytest.raises((Failed, Skipped), match=r"'no_such_module_xyz'") as missing_module:
        _peers.module("no_such_module_xyz")
    assert missing_module.type is outcome
