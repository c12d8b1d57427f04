"""Learning: the environments (gymnasium, PettingZoo), the observation vectors, the
tabular and stable-baselines3 agents, their training, checkpoints and policy files.
Stands on the kernel.
"""
