"""Named network profiles: what a participant's link adds to every byte between browser and server.

A profile's round trip is split evenly between the two directions. Each chunk of bytes the proxy relays is
held for a one-way delay drawn from a normal distribution (mean ``rtt_ms / 2``, standard deviation
``jitter_ms / sqrt(2)``, so the round trip's standard deviation is ``jitter_ms``; never negative), but never
overtakes the chunk before it (TCP delivers in order). With probability ``stall_p`` a chunk starts a stall:
its direction delivers nothing for a pause drawn uniformly from ``stall_ms`` (a burst of losses that TCP
retransmits after a timeout). ``bandwidth_bps`` caps each direction: a chunk takes ``8 * bytes / bandwidth``
seconds on the wire, and the proxy stops reading while more than ``queue_s`` of them wait (so the sender sees
backpressure, as behind a real bottleneck).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NetworkProfile:
    """One link's character (module docstring)."""

    name: str
    rtt_ms: float
    jitter_ms: float = 0.0
    stall_p: float = 0.0
    stall_ms: tuple[float, float] = (250.0, 750.0)
    bandwidth_bps: float | None = None
    queue_s: float = 0.5

    def __post_init__(self) -> None:
        if self.rtt_ms < 0 or self.jitter_ms < 0:
            raise ValueError(f"profile {self.name}: rtt_ms and jitter_ms must be non-negative")
        if not 0 <= self.stall_p <= 1:
            raise ValueError(f"profile {self.name}: stall_p must be in [0, 1]")
        low, high = self.stall_ms
        if not 0 <= low <= high:
            raise ValueError(f"profile {self.name}: stall_ms must be (low, high) with 0 <= low <= high")
        if self.bandwidth_bps is not None and self.bandwidth_bps <= 0:
            raise ValueError(f"profile {self.name}: bandwidth_bps must be positive")
        if self.queue_s <= 0:
            raise ValueError(f"profile {self.name}: queue_s must be positive")

    def describe(self) -> str:
        """A short label for tables: '250 +- 80 ms, 1% stalls, 1 Mbit/s'."""
        parts = [f"{self.rtt_ms:g} +- {self.jitter_ms:g} ms" if self.jitter_ms else f"{self.rtt_ms:g} ms"]
        if self.stall_p:
            parts.append(f"{self.stall_p * 100:g}% stalls")
        if self.bandwidth_bps is not None:
            parts.append(f"{self.bandwidth_bps / 1e6:g} Mbit/s")
        return ", ".join(parts)


#: the named profiles (round trips as online participants see them: docs/frontend.md, "Bad networks")
PROFILES: dict[str, NetworkProfile] = {
    "good": NetworkProfile("good", rtt_ms=30.0),
    "typical": NetworkProfile("typical", rtt_ms=120.0, jitter_ms=30.0),
    "poor": NetworkProfile("poor", rtt_ms=250.0, jitter_ms=80.0, stall_p=0.01, bandwidth_bps=1e6),
}


def profile(name: str) -> NetworkProfile:
    """The profile called ``name``; a clear error for an unknown one."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown network profile {name!r}; choose from {', '.join(PROFILES)}") from None
