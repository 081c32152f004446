"""benchmarks/bench_network.py checks the status of every fmi2 call.

The benchmark drives the Network FMU through raw ctypes calls; a call that fails must stop
it with the call and the FMU's message, not go on timing an instance in the error state.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_network  # noqa: E402

ERROR = 3  # fmi2Error


def failing_driver(call: str, after: int):
    """A Driver class whose raw ``call`` reports fmi2Error from its ``after``-th use on."""

    class FailingDriver(bench_network.Driver):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            real = self.raw[call]
            uses = [0]

            def wrapped(*a):
                uses[0] += 1
                st = real(*a)
                return ERROR if uses[0] >= after else st

            self.raw = {**self.raw, call: wrapped}

    return FailingDriver


@pytest.mark.parametrize(
    "call, after", [("fmi2GetReal", 100), ("fmi2SetReal", 60), ("fmi2DoStep", 5)]
)
def test_a_failing_call_stops_the_benchmark(monkeypatch, call, after):
    monkeypatch.setattr(bench_network, "Driver", failing_driver(call, after))
    with pytest.raises(bench_network.FmiError, match=f"{call}.* returned status {ERROR}"):
        bench_network.main(["--n", "200", "--no-replay"])
