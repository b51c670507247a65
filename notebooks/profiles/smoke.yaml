# smoke profile: the quick look (all notebooks, small sizes); expected_minutes: each notebook's time on 2 cores
# (the one source of the durations the runner prints and the README quotes).
# Results go to results/smoke/ (ignored by git) so the committed paper results stay intact.
results_dir: results/smoke
timeout_s: 900  # per-cell execution timeout, seconds
notebooks:
  01_environment_analysis:
    expected_minutes: 0.5
    parameters:
      tile_size: 16
  02_training:
    expected_minutes: 2
    parameters:
      episodes_8: 40
      episodes_16: 20
      seeds: [0, 1]
      checkpoint_every: 10
  03_evaluation:
    expected_minutes: 0.5
    parameters:
      seeds: [0, 1]
      zone_goals: 4
  04_detector_training:
    expected_minutes: 1
    parameters: {retrain: true, train_recipe: single, n_train_images: 64, train_steps: 30, evaluate: shipped, n_eval_images: 120, n_latency_frames: 10}
  05_angle_algorithm:
    expected_minutes: 1
    parameters: {heading_step_deg: 10.0, n_detector_headings: 24, n_stress_frames: 3, n_edge_fit_frames: 6}
  06_robot_calibration:
    expected_minutes: 1
    parameters: {repeats: 1, sim_time_scale: 50.0, floor_cameras: 1, floor_scenes: 30}
  07_live_run:
    expected_minutes: 0.3
    parameters: {sim_time_scale: 50.0}
  08_open_choices:
    expected_minutes: 2
    parameters: {readings_8: ["a", "d"], seeds_8: 2, episodes_8: 30, literal_seeds: 2, literal_episodes: 5,
                 readings_16: ["a"], min_readings_16: 1, seeds_16: 2, seeds_16_max: 2, episodes_16: 10, n_boot: 500,
                 checkpoint_every: 10, variant_stages: ["16x16-factorial", "8x8-template"], factorial_seeds: 1,
                 screen_seeds: 1}
  09_fleet:
    expected_minutes: 0.7
    parameters: {sim_time_scale: 50.0}
  10_obstacles:
    expected_minutes: 1.5
    parameters: {rooms: ["dynamic-8x8", "crossing-s9n1"], cell_seeds: 1, cell_seeds_max: 1, episodes_small: 4, eval_obstacle_seeds: 1,
                 train: true, workers: 2, checkpoint_every: 2, n_boot: 500, distance_seeds: 1, distance_episodes: 4,
                 study_root: ""}
