"""hsp-kit: reproducible implementation of Erkan & Arserim (2022), Hierarchical Start Position DQN.

The folder tree follows the paper and its data flow; imports only point downwards
(``tests/test_layout.py`` fails on an upward import or a cycle):

- ``kit``     the kit's own machinery, no paper content: the headless notebook runner and its profile
              checks, what notebooks record, statistics over seeds, JSON files
- ``rl``      Sections 2-3 and 5.4: the grid world, the DQN agent, the HSP curriculum, training,
              greedy evaluation, sweeps on Ray, the open-choice study, goal-anywhere zones (imports ``kit`` only)
- ``vision``  Section 4.1 and 5.1-5.3: the rig and its simulated camera, frame checks, the detector,
              the heading algorithm, the grid plot, one perception cycle, stress conditions (imports ``kit`` only)
- ``robot``   Section 4.2 and 5.5: the wire protocol, the serial link, the simulated robot, cameras,
              calibration, the live run (imports ``rl``, ``vision`` and ``kit``)
"""
__version__ = "0.1.0"
