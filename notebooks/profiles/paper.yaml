# paper profile: the whole reproduction with the paper's values. Results go to results/ (committed).
# expected_minutes: what each notebook took on a 2-core machine on a clone (the committed runs reused),
# as wall_s in results/manifest.json records it: the one source of the durations the runner prints and
# the README quotes (tests/test_notebooks.py keeps the README in step).
results_dir: results
timeout_s: 7200  # per-cell execution timeout, seconds
notebooks:
  01_environment_analysis:
    expected_minutes: 0.5
    parameters: {}
  02_training:
    expected_minutes: 0.5  # from the committed runs; training them again (-p resume false): its longest run, 16x16 DQN under (g), took 42 minutes in the study beside other runs
    parameters:
      skip_runs: ["16x16/hsp-gated"]  # about 15 more minutes on 2 cores; run it with -p skip_runs "[]"
  03_evaluation:
    expected_minutes: 0.5
    parameters:
      skip_runs: ["16x16/hsp-gated"]
  04_detector_training:
    expected_minutes: 30  # the widened recipe (30 minutes end to end on 2 cores, 2026-12-21): two fine-tune phases, the decoding rules' tuning renders, the evaluation
    parameters: {retrain: true, train_recipe: widened, evaluate: trained, n_eval_images: 600, n_latency_frames: 20}
  05_angle_algorithm:
    expected_minutes: 17
    parameters: {heading_step_deg: 1.0, n_detector_headings: 360}
  06_robot_calibration:
    expected_minutes: 2
    parameters: {}
  07_live_run:
    expected_minutes: 0.5
    parameters: {}
  08_open_choices:
    expected_minutes: 1  # analyses the committed study runs; it does not train (train: false)
    timeout_s: 259200  # with -p train true its training cells run for hours: three days per cell
    # The study's runs are trained by `python -m hsp_lib.rl.study <stage>` (docs/study.md; `all --status` gives
    # what is open and its cost: tens of CPU-hours on 2 cores), which resumes; this notebook then analyses
    # whatever is finished and says "partial" while runs are open.
    parameters: {workers: 2, train: false}
  09_fleet:
    expected_minutes: 1
    parameters: {}
  10_obstacles:
    expected_minutes: 0.5  # analyses the finished runs under results/obstacles/runs; it does not train (train: false)
    timeout_s: 259200  # with -p train true its training cell runs for days: three days per cell
    # The study's runs are trained by `python -m hsp_lib.rl.obstacle_study --workers N` (resumes; `--status` gives
    # what is open and its projected CPU-hours); this notebook then analyses whatever is finished and says how
    # many runs are missing.
    parameters: {train: false}
