"""The open-choice study (notebook 08): which reading of the paper's open training choices reproduces
its curves, and does its central claim (HSP-DQN above DQN on 16x16, Table 9) hold under it?

The paper leaves open how the minibatch's errors make an update, whether a target network is used and
the discount factor (see the *open* fields of :class:`~hsp_lib.rl.agent.DQNConfig`). A **reading** is
one set of values for those fields (:data:`READINGS`, each with the argument for it). The study trains
every reading x algorithm x seed through the Ray sweep (:mod:`hsp_lib.rl.sweep`), in three stages:

``8x8``       every 8x8 reading x {DQN, HSP-DQN} x ``seeds_8`` seeds, the paper's 3000 episodes;
``8x8-short`` the literal Keras reading (64 single-sample fits per step, about 25x the cost of the
              others) and its batched counterpart on the same budget: ``literal_episodes`` episodes
              and ``literal_seeds`` seeds each (a run over the first 1000 episodes is the exact prefix of
              a 3000-episode run: epsilon decays per episode or update and every random stream is the run's own);
``16x16``     the readings the 8x8 stages cannot rule out (:func:`choose_readings_16`, always the baseline
              (a)) x {DQN, HSP-DQN, HSP-gated} x ``seeds_16`` seeds, 8000 episodes; a cell whose
              95% interval is wider than +-``ci_halfwidth_16`` points gets ``seeds_16_max`` seeds.

Run folders: ``<root>/<stage>/<reading>/<size>x<size>/<algorithm>/seed<k>/`` as the trainer writes them.
What a finished run commits is small: ``config.json``, ``summary.json``, ``log.csv.gz`` and
``qvalues.csv.gz`` (the Q-values of every start state, which is all a greedy evaluation needs); the
weights and checkpoints stay on the machine that trained them (git-ignored). A run counts as finished
only when :mod:`~hsp_lib.rl.rundir` says so (today's training semantics): a run trained under other
semantics is refused with a clear error (:class:`~hsp_lib.rl.rundir.StaleRunError`), never silently mixed in. Everything resumes: finished runs are skipped, unfinished ones continue from their
checkpoints (the sweep's resume), so the study can be stopped and started again at any time.

The package's modules:

- ``plan``      the readings (:data:`READINGS`), stages and algorithms, :class:`StudyPlan`, the runs of a
                stage (:func:`stage_runs`) and their training (:func:`train`)
- ``analysis``  the runs frame (:func:`collect`), learning curves, cell tables, distances to the paper,
                the 16x16 choice rule (:func:`choose_readings_16`), comparisons with the paper's tables,
                compute and status tables
- ``variants``  the variant stages (the factorial, the 8x8 template screen, the 16x16 choices): each
                variant's cell against its reference cell (:func:`factorial_effects`, :func:`template_screen`)
- ``evidence``  the reviewer's questions: small-n tests, solved shares, the paper's run among the seeds,
                per-algorithm floors, the epsilon evidence, the provenance table, the claim table
- ``report``    the verdict: the study's conclusions as sentences (:func:`verdict`)
- ``plots``     the figures (learning curves, every seed's curve, the forest plot)
- ``cli``       ``python -m hsp_lib.rl.study <stage>`` (:func:`main`)

Run-folder logic (names, state, config checks) lives in :mod:`hsp_lib.rl.rundir`; its names the study
uses are re-exported here.
"""
from __future__ import annotations

from ..rundir import FINISHED_FILES, StaleRunError, run_state, split_runs
from .analysis import (
    CELL,
    CELL_VALUES,
    WORKER_COUNTS,
    block_columns,
    blocks_vs_paper,
    cell_table,
    choose_readings_16,
    closest_reading,
    collect,
    cost_table,
    distance_table,
    greedy_vs_paper,
    learning_curves,
    literal_comparison,
    mean_ratio,
    ordering_table,
    overall_distance,
    paper_algorithms,
    paper_curve,
    paper_greedy,
    plain,
    run_costs,
    seeds_needed_16,
    status_table,
    status_totals,
    worst_run,
)
from .cli import main, plan_from_args
from .evidence import (
    PROVENANCE_RULES,
    claim_table,
    distance_floors_by_algorithm,
    epsilon_evidence,
    hsp_minus_dqn_tests,
    paper_epsilon,
    paper_run_placement,
    paper_steps,
    provenance_table,
    reading_differences,
    solved_share,
    step_distance_table,
)
from .plan import (
    ALGORITHMS,
    ALWAYS_CARRIED,
    BASELINE_READING,
    CHOICES_STAGE,
    FACTORIAL_STAGE,
    PROFILE_READING,
    READINGS,
    RESETS_A_STAGE,
    SCREEN_STAGE,
    STAGES,
    TEMPLATE_VARIANTS,
    VARIANT_READING,
    VARIANT_STAGES,
    VARIANTS,
    Reading,
    StudyError,
    StudyPlan,
    Variant,
    finished_runs,
    make_config,
    require_runs,
    run_name,
    stage_runs,
    train,
    variant_cells,
    variant_of,
    variant_runs,
)
from .plots import plot_forest, plot_learning_curves, plot_seed_curves
from .report import ALGORITHM_NAMES, contradictions, decide, epsilon_match, headline, provenance_words, verdict
from .variants import (
    FACTORIAL_CELLS,
    RESETS_CELLS,
    factorial_cells,
    factorial_effects,
    resets_by_reading,
    screen_reference_runs,
    template_screen,
    train_mean,
    variant_comparisons,
)

__all__ = ["READINGS", "Reading", "StudyPlan", "StudyError", "StaleRunError", "FINISHED_FILES", "run_state",
           "split_runs", "stage_runs", "train", "collect", "require_runs",
           "learning_curves", "cell_table", "distance_table", "ordering_table", "choose_readings_16",
           "seeds_needed_16", "verdict", "plot_learning_curves", "plot_forest",
           "ALGORITHMS", "ALGORITHM_NAMES", "BASELINE_READING", "PROFILE_READING", "STAGES", "FACTORIAL_STAGE", "CELL", "CELL_VALUES",
           "make_config", "run_name", "finished_runs", "mean_ratio", "block_columns", "blocks_vs_paper",
           "closest_reading", "cost_table", "greedy_vs_paper", "literal_comparison", "overall_distance",
           "paper_algorithms", "paper_curve", "paper_greedy", "status_table", "status_totals", "worst_run",
           "plot_seed_curves", "main", "plan_from_args", "hsp_minus_dqn_tests", "solved_share",
           "paper_run_placement", "distance_floors_by_algorithm", "paper_epsilon", "epsilon_evidence",
           "provenance_table", "PROVENANCE_RULES", "claim_table", "provenance_words", "plain", "run_costs",
           "WORKER_COUNTS", "ALWAYS_CARRIED", "CHOICES_STAGE", "SCREEN_STAGE", "TEMPLATE_VARIANTS", "VARIANT_STAGES",
           "VARIANTS", "Variant", "variant_cells", "variant_of", "variant_runs", "FACTORIAL_CELLS", "factorial_cells",
           "factorial_effects", "screen_reference_runs", "template_screen", "train_mean", "variant_comparisons", "paper_steps", "step_distance_table", "decide", "epsilon_match", "headline", "contradictions", "reading_differences",
           "RESETS_A_STAGE", "VARIANT_READING", "RESETS_CELLS", "resets_by_reading"]
