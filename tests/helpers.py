"""Shared test helpers."""


class Scripted:
    """A controller replaying a fixed list of decisions, one per block."""

    name = "scripted"

    def __init__(self, decisions):
        self.decisions = list(decisions)

    def decide(self, obs):
        return self.decisions[obs.block]
