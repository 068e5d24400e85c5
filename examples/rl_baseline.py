"""The paper's controller as a policy, through the PettingZoo environment (swarmnav.envs).

    python examples/rl_baseline.py [SCENARIO] [SEED]

Every group is an agent; the policy gives each its scenario's goal as its target (the action
``"target"``), and the paper's hierarchy does the rest: the PD law and eq. 7's congestion
forces move the ellipses, eq. 4 and the safety layer the robots. The episode ends when the run
completes. The same scenario run by ``swarmnav run`` (``World.run``) completes at the same
step: the environment is faithful to the world. Needs the ``rl`` extra
(``pip install 'swarmnav[rl]'``).
"""

import sys

import numpy as np

import swarmnav
import swarmnav.envs

name = sys.argv[1] if len(sys.argv) > 1 else "deviation-2groups"
seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0

env = swarmnav.envs.make_parallel(name, frame_skip=10)
obs, infos = env.reset(seed=seed)
# The paper's controller: every group to its goal (its scenario's last waypoint).
policy = {g.name: np.array(g.path()[-1]) for g in env.world.scenario.groups}
returns = dict.fromkeys(env.possible_agents, 0.0)
env_steps = 0
while env.agents:
    obs, rewards, terminations, truncations, infos = env.step(policy)
    env_steps += 1
    for agent, r in rewards.items():
        returns[agent] += r
info = next(iter(infos.values()))
through_env = info["completion_step"]
print(f"through the env: completed at step {through_env} after {env_steps} env steps "
      f"(frame_skip 10), groups at {info['group_completion_steps']}")  # fmt: skip
print("returns: " + ", ".join(f"{a} {r:.2f}" for a, r in returns.items()))

alone = swarmnav.make(name, seed=seed).run().metrics["completion_step"]
print(f"swarmnav run: completed at step {alone}")
same = through_env is not None and alone is not None and abs(through_env - alone) <= 1
print(f"within one step: {same}")
sys.exit(0 if same else 1)
