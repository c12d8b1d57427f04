"""Runs: run directories and replays, the executor (Ray), sweeps and the cyclic search.
The top room below the command line.
"""
