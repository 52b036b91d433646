"""Several tasks in one SB3 VecEnv: `TaskMixEnv` steps a few `BatchSeamEnv`s (one per task,
each with its own body, seams, placement and clearance features) as one batch of envs, so
that PPO trains one policy on all of them (`seamgen pretrain`).

The tasks share the robot and the tool, hence the observation and action spaces; which
tasks are active can change between rollouts (`set_tasks`, the curriculum), the number of
envs never does (SB3's rollout buffer is sized by it). Env i of the mix is env i − offset
of its task; infos (with `terminal_observation` on episode ends) pass through unchanged."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


class TaskMixEnv(VecEnv):
    def __init__(self, envs: list):
        if not envs:
            raise ValueError("TaskMixEnv needs at least one task env")
        first = envs[0]
        self.render_mode = None
        super().__init__(sum(e.num_envs for e in envs), first.observation_space, first.action_space)
        self.envs: list = []
        self.set_tasks(envs)
        self._actions = None
        self._seed = None

    def set_tasks(self, envs: list) -> None:
        """Make `envs` the active tasks (same spaces, the same total number of envs); call
        reset() before the next step."""
        if sum(e.num_envs for e in envs) != self.num_envs:
            raise ValueError(f"the tasks hold {sum(e.num_envs for e in envs)} envs, the mix {self.num_envs}")
        for e in envs:
            if e.observation_space != self.observation_space or e.action_space != self.action_space:
                raise ValueError("every task of a mix needs the same observation and action spaces")
        self.envs = list(envs)
        self._cuts = np.cumsum([0] + [e.num_envs for e in self.envs])

    def seed(self, seed: int | None = None):
        """Task k's env j gets seed + offset_k + j (as one VecEnv of num_envs would)."""
        self._seed = seed
        for k, e in enumerate(self.envs):
            e.seed(None if seed is None else seed + int(self._cuts[k]))
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self):
        return np.concatenate([e.reset() for e in self.envs])

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rew, done, infos = [], [], [], []
        for k, e in enumerate(self.envs):
            o, r, d, i = e.step(self._actions[self._cuts[k]:self._cuts[k + 1]])
            obs.append(o)
            rew.append(r)
            done.append(d)
            infos.extend(i)
        return np.concatenate(obs), np.concatenate(rew), np.concatenate(done), infos

    def close(self) -> None:
        for e in self.envs:
            e.close()

    def _each(self, indices):
        idx = range(self.num_envs) if indices is None else ([indices] if isinstance(indices, int) else indices)
        for i in idx:
            k = int(np.searchsorted(self._cuts, i, side="right") - 1)
            yield self.envs[k], i - int(self._cuts[k])

    def get_attr(self, attr_name, indices=None):
        return [getattr(e, attr_name) for e, _ in self._each(indices)]

    def set_attr(self, attr_name, value, indices=None) -> None:
        for e, _ in self._each(indices):
            setattr(e, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [getattr(e, method_name)(*method_args, **method_kwargs) for e, _ in self._each(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._each(indices)]
