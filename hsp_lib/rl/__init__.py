"""Reinforcement learning, Sections 2-3 and 5.4 of the paper.

- ``gridworld``  the MiniGrid-Empty environments as the paper uses them, start states, regions, BFS optimum
- ``fastgrid``   a batched numpy twin of the grid world (proven equal to minigrid by tests)
- ``agent``      Table 5's Q-network (with an exact fast path) and ``DQNConfig``
- ``popnet``     the Q-network for a population of N agents at once: stacked weights, hand-written passes, RMSprop
- ``rmsprop_kernel`` RMSprop's step in one pass over each tensor (a small C++ loop torch builds), the same numbers
- ``checks``     checks of a run folder's ``config.json`` fields and ``model.pt`` state_dict before use
- ``curriculum`` Table 7 / Figure 6 start-region schedules and the start-state samplers
- ``training``   the DQN / HSP-DQN training loop (one run or a population), resumable checkpoints
- ``replay``     the replay memory of a population: one ring buffer of transitions per member
- ``runfiles``   a trained run's files for its readers: Q-table, model, torch files
- ``rundir``     one owner of a run folder: its name, state (open, finished, stale), config check, the training semantics and arithmetic keys
- ``golden``     golden training logs that guard the training semantics
- ``evaluation`` greedy evaluation from every start state, the paper's tables, greedy failure analysis
- ``report``     notebook 03's section of ``results/paper_vs_kit.md`` (Tables 1, 2, 8, 9, Section 5.4)
- ``runs``       which runs a profile trains, results aggregated over seeds
- ``sweep``      sweeps of many training runs on Ray, local or on a cluster (``python -m hsp_lib.rl.sweep``)
- ``raysession`` the sweep's Ray connection: a local Ray of its own, or a cluster probed before it is joined
- ``recheck``    the skeptical reader's check: retrain committed runs, same bits or where they fall among their cell's seeds
- ``study``      the open-choice study of notebook 08: readings of the paper's open training choices
- ``zones``      goal anywhere: the zone mapping of Section 5.4 and its exhaustive check
- ``rooms``      rooms with obstacles (Dynamic-Obstacles, SimpleCrossing) in the paper's encoding: layouts, start states, BFS optimum
- ``distance_curriculum`` HSP's levels by path distance to the goal, per layout; schedule and gated samplers
- ``reverse_curriculum``  the reverse curriculum of Florensa et al. 2017 as a start sampler
- ``roomgrid``            a batched numpy twin of the rooms with obstacles (proven equal to the minigrid envs by tests)
- ``room_evaluation``     success, collision and timeout rates per start in the rooms with obstacles
- ``distance_check``      the distance levels on the empty 16x16 room against the main study's squares and DQN cells
"""
