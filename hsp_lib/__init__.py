"""hsp-kit: reproducible implementation of Erkan & Arserim (2022), Hierarchical Start Position DQN.

Modules, each named for what it holds:

- ``gridworld``  the MiniGrid-Empty environments as the paper uses them, start states, regions, BFS optimum
- ``fastgrid``   a batched numpy twin of the grid world (proven equal to minigrid by tests)
- ``record``     what a notebook writes to ``results/`` and the numbers it records
- ``notebooks``  the headless notebook runner (``python -m hsp_lib.notebooks``)
"""
__version__ = "0.1.0"
