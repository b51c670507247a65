# paper profile: the whole reproduction with the paper's values. Results go to results/ (committed).
results_dir: results
timeout_s: 7200  # per-cell execution timeout, seconds
notebooks:
  01_environment_analysis:
    expected_minutes: 0.5
    parameters: {}
  02_training:
    expected_minutes: 40
    parameters: {}
  03_evaluation:
    expected_minutes: 1
    parameters: {}
