"""The AVs: the planner (P1 / P2 in CasADi), the fleets that plan against the announced
greens, the queue prediction and the V2I channel. Pure: SUMO is read by the kernel.
"""
