"""The controllers of a user's net, one per signal.

A controller sees one signal's :class:`~avsignal.kernel.netloop.SignalObservation` and returns the
index of the green phase for block k + d_a (``decide(obs) -> int``). Baselines on any net:
``fixed``, the net's own programs run by SUMO (its fixed time, or its actuated logic where
the net has one); ``actuated``, SUMO's actuated logic over the net's own program (what
netconvert's ``--tls.default-type actuated`` gives, loaded beside the net); and
``maxpressure``, delayed max-pressure over the program's green phases. ``qlearning`` is
the paper's agent per signal, trained by ``avsignal train --net``; ``dqn`` and ``ppo``, one
stable-baselines3 network shared by the signals (``train --net --agent dqn|ppo``,
:mod:`avsignal.learning.netdeep`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol
from xml.sax.saxutils import quoteattr

from avsignal.config import ConfigError
from avsignal.kernel.netloop import NET_PROGRAMS, NetSetup, NetSignal, SignalObservation
from avsignal.signals.netspec import SignalSpec, is_green_state
from avsignal.signals.protocol import SumoProgram

# fixed, actuated: programs SUMO runs; qlearning, dqn, ppo: avsignal train --net's policy
NET_CONTROLLERS = ("actuated", "dqn", "fixed", "maxpressure", "ppo", "qlearning")
NET_POLICY_CONTROLLERS = ("dqn", "ppo", "qlearning")  # the ones that read --policy
PROGRAM_CONTROLLERS = ("actuated", "fixed")

# netconvert's defaults for an actuated light (--tls.min-dur, --tls.max-dur): the users'
# vTypes are theirs, so SUMO's own gap rule (max-gap 3 s) is kept too
ACTUATED_MIN_GREEN = 5.0  # [s]
ACTUATED_MAX_GREEN = 50.0  # [s]
ACTUATED_ID = "avsignal-actuated"


class NetController(Protocol):
    """One signal's controller: the green phase (index of its greens) for block k + d_a."""

    name: str

    def decide(self, obs: SignalObservation) -> int: ...


@dataclass
class NetMaxPressure:
    """Delayed max-pressure over green phases: the green whose green links carry the most
    vehicles in the control zones minus on their outgoing lanes (ties: the first)."""

    signal: NetSignal
    name: str = "maxpressure"

    def __post_init__(self) -> None:
        spec = self.signal.spec
        lane_in = {lane: i for i, lane in enumerate(spec.incoming)}
        lane_out = {lane: i for i, lane in enumerate(self.signal.outgoing)}
        # per green, the (incoming, outgoing) lane indices of its green links
        self._moves = [[(lane_in[k.from_lane], lane_out[k.to_lane]) for k in spec.links
                        if g.state[k.index] in "Gg"] for g in spec.greens]

    def decide(self, obs: SignalObservation) -> int:
        pressure = [sum(obs.counts[i] - obs.outgoing[o] for i, o in moves)
                    for moves in self._moves]
        return max(range(len(pressure)), key=lambda g: (pressure[g], -g))


def make_net_controllers(name: str, setup: NetSetup, signals: tuple[NetSignal, ...],
                         seed: int, policy: Path | None = None
                         ) -> dict[str, NetController] | None:
    """One controller per signal (None: ``fixed`` or ``actuated``, a program SUMO runs,
    :func:`net_program`);
    ``qlearning`` reads each signal's table from ``policy`` (avsignal train --net), ``dqn``
    and ``ppo`` the shared network (train --net --agent dqn|ppo); it must not have
    trained on the run's ``seed``."""
    if (policy is None) == (name in NET_POLICY_CONTROLLERS):
        raise ConfigError(f"--policy={str(policy)!r}: " + (
            f"must name the policy.json of avsignal train --net for --controller {name}"
            if policy is None else f"is read only by --controller "
            f"{' | '.join(NET_POLICY_CONTROLLERS)}, not {name}"))
    if name in PROGRAM_CONTROLLERS:
        return None
    if name == "maxpressure":
        return {s.spec.tl_id: NetMaxPressure(s) for s in signals}
    if name == "qlearning":
        from avsignal.learning.netlearning import load_net_policy

        assert policy is not None
        return dict(load_net_policy(policy, setup, tuple(s.spec for s in signals),
                                    seed=seed))
    if name in ("dqn", "ppo"):
        from avsignal.learning.netdeep import load_net_deep_policy

        assert policy is not None
        return dict(load_net_deep_policy(policy, setup, tuple(s.spec for s in signals),
                                         seed=seed, agent=name))
    raise ConfigError(f"--controller={name!r}: must be one of {', '.join(NET_CONTROLLERS)} "
                      "on a user's net")



def net_policy_kind(policy: Path) -> str:
    """The controller that reads ``policy``: ``qlearning`` for ``train --net``'s tables,
    ``dqn`` or ``ppo`` for its network (a one-line ConfigError for anything else)."""
    from avsignal.files import read_json
    from avsignal.learning.netdeep import NET_DEEP_SCHEMA
    from avsignal.learning.netlearning import NET_POLICY_SCHEMA
    from avsignal.learning.qlearning import MAX_POLICY_BYTES

    data = read_json(Path(policy), "--policy", MAX_POLICY_BYTES, "a complete JSON policy file")
    schema = data.get("schema") if isinstance(data, dict) else None
    if schema == NET_POLICY_SCHEMA:
        return "qlearning"
    if schema == NET_DEEP_SCHEMA and data.get("agent") in ("dqn", "ppo"):
        return str(data["agent"])
    raise ConfigError(f"--policy={str(policy)!r}: must be a policy.json of avsignal train "
                      f"--net (schema {NET_POLICY_SCHEMA} or {NET_DEEP_SCHEMA}), not "
                      f"{schema!r}")


def net_program(name: str, signals: tuple[NetSignal, ...]) -> SumoProgram | None:
    """The program SUMO runs for controller ``name`` (None: the controllers decide)."""
    if name == "fixed":
        return NET_PROGRAMS
    if name == "actuated":
        return actuated_program(tuple(s.spec for s in signals))
    return None


def actuated_program(specs: tuple[SignalSpec, ...], min_green: float = ACTUATED_MIN_GREEN,
                     max_green: float = ACTUATED_MAX_GREEN) -> SumoProgram:
    """SUMO's actuated logic over each signal's own program: its phases in its order and
    with its transitions, each green extended by traffic between ``min_green`` and
    ``max_green`` [s] (SUMO places the detectors of an actuated light itself)."""
    if not 0 < min_green <= max_green:
        raise ConfigError(f"actuated min_green={min_green!r}, max_green={max_green!r}: "
                          "must be 0 < min_green <= max_green [s]")
    logics = []
    for spec in specs:
        phases = []
        for p in spec.phases:
            nxt = f' next="{" ".join(map(str, p.next))}"' if p.next else ""
            timing = (f'duration="{min_green:g}" minDur="{min_green:g}" '
                      f'maxDur="{max_green:g}"' if is_green_state(p.state)
                      else f'duration="{p.duration:g}"')
            phases.append(f'        <phase {timing} state="{p.state}"{nxt}/>\n')
        logics.append(f'    <tlLogic id={quoteattr(spec.tl_id)} type="actuated" '
                      f'programID="{ACTUATED_ID}" offset="0">\n{"".join(phases)}'
                      "    </tlLogic>\n")
    return SumoProgram(ACTUATED_ID, "".join(logics))
