"""hsp-kit: reproducible implementation of Erkan & Arserim (2022), Hierarchical Start Position DQN.

Modules, each named for what it holds:

- ``gridworld``  the MiniGrid-Empty environments as the paper uses them, start states, regions, BFS optimum
- ``fastgrid``   a batched numpy twin of the grid world (proven equal to minigrid by tests)
- ``agent``      Table 5's Q-network (with an exact fast path), ``DQNConfig``, replay memory
- ``curriculum`` Table 7 / Figure 6 start-region schedules and the start-state samplers
- ``training``   the DQN / HSP-DQN training loop, resumable checkpoints, parallel runs
- ``evaluation`` greedy evaluation from every start state, the paper's tables
- ``zones``      goal anywhere: the zone mapping of Section 5.4 and its exhaustive check
- ``scene``      the simulated top-view camera (800x600, 2.1 x 1.6 m) with seeded domain randomisation
- ``frames``     checks that a camera frame is usable; bad input raises ValueError naming the problem
- ``detector``   the CNN that finds robot and target: model, training, inference, checkpoints, real-photo folder
- ``detector_eval`` recall, precision, AP@0.5, centre error, latency and Figure 19 drawing
- ``heading``    the robot's heading: the paper's Figure 21 algorithm, a robust variant, Figure 22 turn logic
- ``heading_eval`` sweeps of the heading methods over headings, randomisations and box jitter
- ``gridplot``   equations 2-4: plot step and centres, nearest plot, corrections, Figures 20/23
- ``perception`` one perception cycle: detect, heading, grid plot, corrections
- ``protocol``   the robot's wire format: Figure 14/15's packet in a CRC frame, ACK/NACK/status, exactly-once
- ``link``       the host side of the radio link over any pyserial URL, with timeouts, retries and clear errors
- ``simrobot``   the simulated robot behind a pty (``python -m hsp_lib.simrobot``)
- ``camera``     camera sources: OpenCV capture and the simulated camera
- ``calibration`` Table 3's readings, camera-measured test moves, counts per cm and per degree by least squares
- ``live``       the closed-loop live run of Section 5 and its CLI (``python -m hsp_lib.live``)
- ``liveplot``   the live run's figures (20, 23, 26-28, trajectory)
- ``record``     what a notebook writes to ``results/`` and the numbers it records
- ``notebooks``  the headless notebook runner (``python -m hsp_lib.notebooks``)
"""
__version__ = "0.1.0"
