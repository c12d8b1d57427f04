"""Lossy, late V2I: when each broadcast of the signal plan reaches which AVs.

Pure (no SUMO): the loop sends each block's decision (:meth:`Channel.send`), asks at every
step for the broadcasts due (:meth:`Channel.arrivals`), and draws who hears each one
(:meth:`Channel.deliver`); the fleets decide what an AV that missed one does
(:mod:`avsignal.avs.fleet`). The rules (``avs.v2i_loss``, ``avs.v2i_latency``):

- a broadcast sent at step s arrives at step s + ``latency_steps`` (at most one block
  later, so broadcasts arrive in the order sent, at most one per signal in flight besides
  the new one);
- it reaches each AV on the network (on a user's net: on its signal's approaches) at its
  arrival independently with probability 1 - ``loss``: one uniform draw per AV, in sorted
  id order, from the run's own "v2i" stream (:func:`avsignal.kernel.loop.rng_streams`), so the
  losses are seeded and no other stream's draws move; with ``loss`` = 0 nothing is drawn;
- an AV that enters after a broadcast arrived and catches up on it on entry (the all-AV
  fleet plans at once from the last broadcast) hears it with the same probability (one
  draw; :meth:`Channel.hears_last`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Message:
    """One broadcast: block k's decision for block k + d_a, sent at ``t_sent`` = t_k."""

    sent_step: int  # [steps] simulation step at which it was sent
    due_step: int  # [steps] simulation step at which it arrives
    t_sent: float  # [s] t_k
    green_lanes: tuple[int, ...]  # green in block k + d_a
    amber: bool  # block k + d_a opens with amber
    lights: Any = None  # each arm's committed light (avsignal.avs.predict.lights)
    # what else the sender needs back at the arrival (a user's net: the signal and its
    # committed windows, avsignal.kernel.netloop.NetAVDriver); the channel never reads it
    payload: Any = None


@dataclass
class Channel:
    """The broadcasts in flight and who heard them, with the run's counts."""

    loss: float  # [-] probability that an AV misses a broadcast, in [0, 1]
    latency_steps: int  # [steps] from sending to arrival, >= 0
    rng: np.random.Generator | None = None  # needed only with loss > 0

    sent: int = 0  # broadcasts sent
    arrived: int = 0  # broadcasts arrived (sent less those still in flight)
    receptions: int = 0  # (AV, broadcast) pairs that reached the AV
    missed: int = 0  # (AV, broadcast) pairs lost
    last: Message | None = None  # the last broadcast to arrive
    heard_by: set[str] = field(default_factory=set)  # AVs that heard at least one
    missed_by: set[str] = field(default_factory=set)  # AVs that missed at least one
    _in_flight: deque[Message] = field(default_factory=deque)

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss={self.loss!r}: must be in [0, 1]")
        if self.latency_steps < 0:
            raise ValueError(f"latency_steps={self.latency_steps!r}: must be >= 0")
        if self.loss > 0.0 and self.rng is None:
            raise ValueError("a lossy channel needs its rng")

    def send(self, step: int, t_sent: float, green_lanes: tuple[int, ...], amber: bool,
             lights: Any = None, payload: Any = None) -> Message:
        """Send block k's decision at simulation step ``step`` (t_k = ``t_sent``)."""
        msg = Message(step, step + self.latency_steps, t_sent, tuple(green_lanes),
                      bool(amber), lights, payload)
        self._in_flight.append(msg)
        self.sent += 1
        return msg

    def arrivals(self, step: int) -> list[Message]:
        """The broadcasts that arrive at ``step`` (or were due before), oldest first."""
        q = self._in_flight
        out = []
        while q and q[0].due_step <= step:
            out.append(q.popleft())
        if out:
            self.arrived += len(out)
            self.last = out[-1]
        return out

    @property
    def in_flight(self) -> int:
        """Broadcasts sent and not arrived yet."""
        return len(self._in_flight)

    def _draw(self) -> bool:
        """One AV hears one broadcast (True) with probability 1 - loss."""
        if self.loss == 0.0:
            return True
        assert self.rng is not None, "a lossy channel has its rng (__post_init__)"
        return bool(self.rng.random() >= self.loss)

    def deliver(self, vehicles: Iterable[str]) -> set[str]:
        """Who, among ``vehicles`` (the AVs on the network when a broadcast arrives), hears
        it: one draw each, in sorted order."""
        heard = set()
        for vid in sorted(vehicles):
            ok = self._draw()
            self._count(vid, ok)
            if ok:
                heard.add(vid)
        return heard

    def hears_last(self, vehicle: str) -> bool:
        """An AV entering after a broadcast arrived catches up on the last one: heard?
        (False, and no draw, if none has arrived.)"""
        if self.last is None:
            return False
        ok = self._draw()
        self._count(vehicle, ok)
        return ok

    def _count(self, vid: str, ok: bool) -> None:
        if ok:
            self.receptions += 1
            self.heard_by.add(vid)
        else:
            self.missed += 1
            self.missed_by.add(vid)

    def summary(self) -> dict[str, Any]:
        """The channel's counts for summary.json."""
        return {"loss": self.loss, "latency_steps": self.latency_steps,
                "broadcasts_sent": self.sent, "broadcasts_arrived": self.arrived,
                "broadcasts_in_flight": self.in_flight, "receptions": self.receptions,
                "missed": self.missed, "avs_heard_any": len(self.heard_by),
                "avs_missed_any": len(self.missed_by)}
