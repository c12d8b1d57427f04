"""The kernel: the one room that talks to SUMO (``sumo``; ``gui`` for sumo-gui), the
staging of a run's inputs, the control loops and the AV driver that commands speeds.
Above world, signals, avs and measures; nothing below imports it.
"""
