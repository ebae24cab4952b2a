"""The lockstep runner re-requests a step whose grant was lost instead of waiting out the grant timeout.

Under a flood of the API port the kernel drops datagrams a full socket buffer cannot hold, step
requests and grants among them; each loss used to cost ``grant_timeout_s`` (0.5 s) and a switch
to free-running. A fake vehicle here "loses" the first grant of every step: the runner must get
each step on its re-sent request and never announce a silent client. No wall-clock figure is
asserted: the grant timeout is long (5 s), so only a missing re-request can trip it.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import Counter

from mavlink_bridge import lockstep
from mavlink_bridge.link import AdaptiveSpin
from plant_sitl.server.runner import RunConfig, run


class LossyGrantVehicle:
    """A SteppableVehicle whose companion answers every request, but the first grant of each step is lost."""

    chunk_s = 0.004
    steps_per_chunk = 4

    def __init__(self) -> None:
        self.links: list[object] = []
        self.t = 0.0
        self.requests: Counter[int] = Counter()
        self.texts: list[str] = []
        self._grant: int | None = None
        self.sent: list[str] = []  # "heartbeat" / "request", in order

    @property
    def time_s(self) -> float:
        return self.t

    def poll(self) -> None:
        pass

    def wait_input(self, timeout_s: float, spin: AdaptiveSpin | None = None) -> None:
        time.sleep(min(timeout_s, 0.002))

    def batched(self) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext()

    def advance_to(self, time_s: float, *, defer_secondary: bool = False) -> None:
        self.t = time_s

    def flush_deferred(self) -> None:
        pass

    def send_step_request(self) -> int:
        ns = lockstep.time_to_ns(self.t)
        self.sent.append("request")
        self.requests[ns] += 1
        if self.requests[ns] >= 2:  # the first grant of this step never arrives
            self._grant = ns + 20_000_000
        return ns

    def take_grant(self) -> int | None:
        granted, self._grant = self._grant, None
        return granted

    def send_heartbeat(self) -> None:
        self.sent.append("heartbeat")

    def announce(self, severity: int, text: str) -> None:
        self.texts.append(text)

    def flush_log(self) -> None:
        pass


def test_a_lost_grant_is_re_requested_and_lockstep_stays_engaged() -> None:
    vehicle = LossyGrantVehicle()
    stop = threading.Event()
    timer = threading.Timer(60.0, stop.set)  # a bound for a broken runner, never reached when it works
    timer.start()
    try:
        run(vehicle, RunConfig(lockstep=True, duration_s=0.2, grant_timeout_s=5.0, spin_s=0.0), stop)
    finally:
        timer.cancel()
    assert not stop.is_set(), "the runner needed the grant timeout: lost grants were not re-requested"
    assert vehicle.t >= 0.2 - 1e-9
    assert vehicle.texts == []  # never "Lockstep client silent: free-running"
    assert len(vehicle.requests) == 10 and all(n >= 2 for n in vehicle.requests.values())


def test_the_first_step_request_goes_out_with_a_heartbeat() -> None:
    """A client that waits for the HEARTBEAT before it grants (MAVSDK, wait_for_vehicle) finds the vehicle at
    once, not after the REQUEST_RESEND_S re-send (it cost every campaign flight 0.25 s of start-up)."""
    vehicle = LossyGrantVehicle()
    run(vehicle, RunConfig(lockstep=True, duration_s=0.02, grant_timeout_s=5.0, spin_s=0.0), threading.Event())
    assert vehicle.sent[:2] == ["heartbeat", "request"]
