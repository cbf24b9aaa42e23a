"""A MAVLink transport in memory: datagrams in, packets out (the endpoint tests' stand-in for a socket)."""

from __future__ import annotations

import collections

from link.mavlink.transport import Transport


class MemoryTransport(Transport):
    """Datagrams in, packets out, in memory."""

    datagrams = True

    def __init__(self) -> None:
        self.inbox: collections.deque[bytes] = collections.deque()
        self.outbox: list[bytes] = []
        self.dropped = 0

    def receive(self, max_chunks: int) -> list[bytes]:
        out = []
        while self.inbox and len(out) < max_chunks:
            out.append(self.inbox.popleft())
        return out

    def write(self, buf: bytes) -> bool:
        self.outbox.append(bytes(buf))
        return True

    def close(self) -> None:
        self.inbox.clear()
