"""Signals: any net's traffic lights as plain data, the delayed schedule of greens, the
invariant monitor and the controller protocol. Pure; stands on config and the world.
"""
