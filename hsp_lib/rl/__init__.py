"""Reinforcement learning, Sections 2-3 and 5.4 of the paper.

- ``gridworld``  the MiniGrid-Empty environments as the paper uses them, start states, regions, BFS optimum
- ``fastgrid``   a batched numpy twin of the grid world (proven equal to minigrid by tests)
- ``agent``      Table 5's Q-network (with an exact fast path), ``DQNConfig``, replay memory
- ``curriculum`` Table 7 / Figure 6 start-region schedules and the start-state samplers
- ``training``   the DQN / HSP-DQN training loop, resumable checkpoints
- ``evaluation`` greedy evaluation from every start state, the paper's tables
- ``runs``       run names, which runs a profile trains, results aggregated over seeds
- ``zones``      goal anywhere: the zone mapping of Section 5.4 and its exhaustive check
"""
