"""Perception from the top-view camera, Sections 4.1 and 5.1-5.3 of the paper.

- ``rig``        the physical rig's constants as one frozen dataclass (frame, px/cm, robot, target, plots)
- ``scene``      the simulated top-view camera (800x600, 2.1 x 1.6 m) with seeded domain randomisation,
                 an optional tilted, distorted camera model and the printed calibration board
- ``frames``     checks that a camera frame is usable; bad input raises ValueError naming the problem
- ``detector``   the CNN that finds robot and target: model, training, inference, checkpoints, real photos
- ``widened``    the widened detector training recipe of the default weights and its tuned decoding rules
- ``detector_eval`` recall, precision, AP@0.5, centre error, latency and Figure 19 drawing
- ``heading``    the robot's heading: the paper's Figure 21 algorithm, a robust variant, Figure 22 turn logic
- ``heading_eval`` sweeps of the heading methods over headings, randomisations and box jitter
- ``floorcal``   floor-plane calibration: lens and camera-to-floor homography from a chessboard, floor models
- ``floorcal_eval`` the calibration on the simulated camera: recovery, cells/corrections with and without it
- ``gridplot``   equations 2-4: plot step and centres, nearest plot, corrections, Figures 20/23
- ``perception`` one perception cycle: detect, heading, grid plot (or a fixed one), corrections
- ``stress``     stress-condition families (shadow, highlight, occluder, out of frame, dark, ...) and their table
- ``identity``   a robot's identity on its plate: the colour code (four dots, 27 identities), drawn and read
- ``fleet_scene`` the simulated camera with several robots, each with its code; the stress families on a fleet
- ``fleet``      one perception cycle for a fleet: every robot, its heading and identity, refused not guessed
- ``fleet_stress`` the stress families with a fleet in view: identity recall, wrong identities, headings
- ``report``     the perception notebooks' sections of ``results/paper_vs_kit.md`` (detector: 04, heading: 05)
"""
