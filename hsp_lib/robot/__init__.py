"""The robot and the live run, Sections 4.2 and 5.5 of the paper.

- ``protocol``    the wire format: Figure 14/15's packet in a CRC frame, ACK/NACK/status, exactly-once
- ``link``        the host side of the radio link over any pyserial URL, with timeouts, retries, clear errors
- ``fleet``       several robots behind one RF controller: a link per robot on one port, the emergency stop, ids
- ``airtime``     LoRa time on air at the firmware's settings and what the polled channel gives each robot
- ``simrobot``    the simulated robot behind a pty (``python -m hsp_lib.robot.simrobot``)
- ``camera``      camera sources: OpenCV capture and the simulated camera
- ``session``     one session with the robot: port and camera opened and closed together, measured poses and moves
- ``calibration`` Table 3's readings, the test moves a session makes, counts per cm and per degree by least squares
- ``planner``     the path planner as pure functions of Q-values and the grid (greedy, loop repair, coverage)
- ``fleet_plan``  several robots to their targets: the network's paths, conflict-based search, ``GaveUp``
- ``fleet_grid``  the fleet planner's grid: moves, distances, conflicts, the exact joint search
- ``live``        the closed-loop live run of Section 5 and its CLI (``python -m hsp_lib.robot.live``)
- ``floorsetup``  what a live run measures on (floor section or box step, the simulated camera) and the default paths
- ``fleet_live``  several robots to their targets from the camera: every robot's pose, the fleet plan in lockstep
- ``fleet_camera`` the simulated fleet's camera (a hand over one robot on demand) and the true poses' monitor
- ``fleet_cli``   the live CLI driving a fleet (``python -m hsp_lib.robot.live --robots 3``)
- ``fleet_liveplot`` the fleet run's figures: each robot's track, the GIF
- ``fleet_report`` notebook 09's section of ``results/paper_vs_kit.md``
- ``liveplot``    the live run's figures (20, 23, 26-28, trajectory)
- ``report``      the robot notebooks' sections of ``results/paper_vs_kit.md`` (calibration: 06, live run: 07)
"""
