"""The gymnasium environment: the one control loop, stepped one block at a time.

Observation: the paper's information state I_k = (X_k, a_{k-d_a}, ..., a_{k-1}) as a
``MultiDiscrete``: the vehicle count of each lane's control zone (0..N_max), then the
d_a decisions already taken (0: pair (1,3), 1: pair (2,4)). Action: ``Discrete(2)``, the
pair green in block k + d_a. Reward: ||W X_k||_1 - ||W X_{k+1}||_1 of the block just run,
the augmented MDP's g_a(I_k, a_k, I_{k+1}) = g(X_k, a_{k-d_a}, X_{k+1}).

Each episode starts from an empty intersection and is truncated after ``episode_blocks``
blocks (never terminated: the paper's task has no terminal state). Episode e of a run
with seed s runs SUMO and the demand on ``episode_seed(s, e)``.
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
from pathlib import Path

import gymnasium as gym
import numpy as np

from avsignal.config import Scenario
from avsignal.controllers.qlearning import ACTIONS, action_of
from avsignal.files import LockedFolder
from avsignal.loop import ControlLoop, Observation

TEMP_PREFIX = "avsignal-env-"  # the environment's own temporary folders


def episode_seed(seed: int, episode: int) -> int:
    """The SUMO / demand seed of episode ``episode`` of a run seeded ``seed``: episode 0 is
    the run seed itself, later ones are drawn from SeedSequence([seed, episode])."""
    if episode == 0:
        return seed
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0] % 2**31)


class AVSignalEnv(gym.Env):
    """One signalised intersection in SUMO; one step is one 15 s block."""

    metadata = {"render_modes": []}

    def __init__(self, scenario: Scenario, seed: int = 0, episode_blocks: int = 240,
                 work_dir: str | Path | None = None, outputs: bool = False) -> None:
        super().__init__()
        self.scenario, self.base_seed, self.episode_blocks = scenario, seed, episode_blocks
        self.outputs = outputs
        self._own_dir = work_dir is None
        self._cleanup = None
        if work_dir is None:
            # a locked temporary folder: it goes at close(), else when the env is collected
            # or the interpreter exits; a killed process's is removed by the next env
            tmp = Path(tempfile.gettempdir())
            LockedFolder.clean_stale(tmp, TEMP_PREFIX)
            folder = LockedFolder(tmp, TEMP_PREFIX)
            self._cleanup = weakref.finalize(self, folder.release)
            work_dir = folder.path
        self.work_dir = Path(work_dir)
        d_a, n_max = scenario.timing.delay_blocks, scenario.demand.n_max
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self.observation_space = gym.spaces.MultiDiscrete([n_max + 1] * 4 + [2] * d_a)
        self.loop: ControlLoop | None = None
        self.episode = -1

    def encode(self, obs: Observation) -> np.ndarray:
        """The Observation as the MultiDiscrete vector."""
        n_max = self.scenario.demand.n_max
        counts = [min(int(q), n_max) for q in obs.queues]
        return np.array(counts + [action_of(p) for p in obs.pending], dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.base_seed, self.episode = seed, -1
        self.episode += 1
        if self.loop is not None:
            self.loop.close()
            if not self.outputs:  # nothing worth keeping from the last episode
                shutil.rmtree(self.loop.work_dir, ignore_errors=True)
        run_seed = episode_seed(self.base_seed, self.episode)
        duration = self.episode_blocks * self.scenario.timing.block
        self.loop = ControlLoop(self.scenario, run_seed, duration,
                                self.work_dir / f"episode{self.episode}", outputs=self.outputs)
        obs = self.loop.reset()
        return self.encode(obs), {"observation": obs, "seed": run_seed, "episode": self.episode}

    def step(self, action):
        assert self.loop is not None, "reset() first"
        obs = self.loop.step_block(ACTIONS[int(action)])
        rec = self.loop.blocks[-1]
        # plain, comparable data (the whole record: self.loop.blocks[-1])
        info = {"observation": obs, "block": rec.block, "outflow": rec.outflow,
                "in_system": rec.in_system, "blocked_arrivals": rec.blocked_arrivals}
        return self.encode(obs), float(rec.reward), False, self.loop.done, info

    def close(self) -> None:
        if self.loop is not None:
            self.loop.close()
            self.loop = None
        if self._cleanup is not None:
            self._cleanup()  # removes the folder once; later calls do nothing
