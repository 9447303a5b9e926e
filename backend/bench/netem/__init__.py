"""Bad networks on loopback: named profiles (latency, jitter, stalls, a bandwidth cap) and a TCP proxy that
applies one between the browser and ``interject serve`` (HTTP and the episode WebSocket alike).

The network bench (``backend/bench/network.py``) and the browser tests (``tests/e2e/test_offline.py``: the
reconnect test under the poor profile; ``tests/e2e/test_network.py``: the bench) use it.
"""

from backend.bench.netem.profiles import PROFILES, NetworkProfile, profile
from backend.bench.netem.proxy import ShapingProxy

__all__ = ["PROFILES", "NetworkProfile", "ShapingProxy", "profile"]
