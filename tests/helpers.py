"""Shared test helpers."""


class Scripted:
    """A controller replaying a fixed list of decisions, one per block."""

    name = "scripted"

    def __init__(self, decisions):
        self.decisions = list(decisions)

    def decide(self, obs):
        return self.decisions[obs.block]


def drive_to_end(loop, controller):
    """Step a loop that is already reset to its end with ``controller``, then close it
    (tests that hook into the running SUMO between reset and the first block)."""
    try:
        obs = loop.observation
        while not loop.done:
            obs = loop.step_block(controller.decide(obs))
    finally:
        loop.close()
