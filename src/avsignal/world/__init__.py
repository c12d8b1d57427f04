"""The world: nets (the built-in intersection, built by netconvert), demand, drivers.

Pure data and physics below the signals: what a run's traffic is and how it moves when the
loop, not SUMO, drives it (the paper's IDM). Imports only config and files.
"""
