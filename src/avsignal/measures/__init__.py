"""Measures: a run's records as plain data, what is measured step by step from plain
readings (recorder, tally) and the tables and summaries made from them. No SUMO.
"""
