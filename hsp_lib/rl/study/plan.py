"""The study's plan: the readings of the paper's open training choices, the stages and their
algorithms, :class:`StudyPlan`, the runs of each stage and their training through the Ray sweep."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..agent import DQNConfig
from ..rundir import config_run_name, format_value, split_runs


@dataclass(frozen=True)
class Reading:
    """One reading of the paper's open training choices."""

    key: str
    """Short label used in run folders and tables (``a`` .. ``h``)."""
    name: str
    """What the reading is, in a few words."""
    fields: Mapping[str, Any]
    """The :class:`DQNConfig` values that make the reading (every other field keeps the paper's value)."""
    argument: str
    """Why a careful reader of the paper could pick it."""


READINGS: dict[str, Reading] = {r.key: r for r in [
    Reading("a", "Keras template, epsilon decayed per episode (summed loss, no target network, gamma 0.95)",
            {"loss_reduction": "sum", "target_update": 0, "gamma": 0.95},
            "The kit's paper profile until the study (the study's baseline, always trained on 16x16). The "
            "paper's Table 6 (memory 2000, per-episode epsilon decay 0.9995, "
            "epsilon floor 0.001) matches the widely copied Keras DQN template, which has gamma 0.95, no target "
            "network and a timeout treated as terminal; the summed squared error is the simplest batched form."),
    Reading("b", "literal Keras template: 64 single-sample fits per step, epsilon decayed per update",
            {"loss_reduction": "keras_per_sample", "target_update": 0, "gamma": 0.95, "eps_decay_per": "update"},
            "The template calls model.fit on each of the 64 sampled transitions in turn (Keras mse over the 3 "
            "outputs, each target from the network as it is at that moment), then multiplies epsilon by 0.9995 "
            "at the end of that replay() call, once per update (as in (f)). The paper's Table 8 (331,681 steps "
            "in 8.3 h on an RTX 2070, about 90 ms a step) fits 64 fit calls a step, not one batched update."),
    Reading("c", "batched Keras mse: one update on the sum of the per-sample mse losses, epsilon decayed per episode",
            {"loss_reduction": "keras_batched", "target_update": 0, "gamma": 0.95},
            "The cheap batched counterpart of (b): the same per-sample losses (squared error / 3) summed into one "
            "update. Equal to (b) only to first order (bench/train_throughput.py measures the gap); also what a "
            "re-implementer who batches the template's loop would write."),
    Reading("d", "batch-mean loss, no target network",
            {"loss_reduction": "mean", "target_update": 0, "gamma": 0.95},
            "The default of every modern DQN library (mean squared or Huber error over the minibatch). Its "
            "updates are 64x smaller than (a)'s, which slows DQN's learning towards the paper's slow DQN curves."),
    Reading("e", "batch-mean loss with a target network (every 500 updates)",
            {"loss_reduction": "mean", "target_update": 500, "gamma": 0.95},
            "Textbook DQN (Mnih et al. 2015): a target network stabilises bootstrapping. The paper says 'DQN' "
            "and cites the standard algorithm, so a reader may assume its target network; the period is open."),
    Reading("f", "Keras template, epsilon decayed per update (otherwise as (a); the paper profile after the 8x8 stage)",
            {"loss_reduction": "sum", "target_update": 0, "gamma": 0.95, "eps_decay_per": "update"},
            "Reading (a) with one change: the Keras template multiplies epsilon by 0.9995 inside replay(), "
            "after every update, not after every episode. Tables 1 and 2 print epsilon per episode, but their "
            "step counts need a near-greedy agent early: 8x8 DQN takes 4127 steps over episodes 500-1000 at "
            "99.8% success, while under (a) epsilon is still 0.6-0.78 there (the kit's (a) takes about 13,600). "
            "Added by the study after the 8x8 results of (a) and (c) (its plan allowed a further reading 'if the 8x8 results point "
            "there')."),
    Reading("g", "batched Keras template: the per-sample mse losses summed into one update, epsilon decayed per update (the paper profile since the study)",
            {"loss_reduction": "keras_batched", "target_update": 0, "gamma": 0.95, "eps_decay_per": "update"},
            "The cheap batched counterpart of the literal template (b), with the template's per-update epsilon "
            "decay: (c)'s loss with (f)'s decay. Its updates are a third of (f)'s (Keras mse divides by the 3 "
            "outputs). Added by the study after the 8x8 results of (f): (f) learns faster than the paper in "
            "episodes 1-500 (DQN 92% against 77.4%) and the per-episode readings slower, so a smaller update "
            "with per-update decay is the next candidate."),
    Reading("h", "batch-mean loss, no target network, epsilon decayed per update",
            {"loss_reduction": "mean", "target_update": 0, "gamma": 0.95, "eps_decay_per": "update"},
            "(d)'s batch-mean loss with (f)'s per-update epsilon decay: the modern library default for the loss "
            "with the template's decay. Its updates are 64x smaller than (f)'s; added with (g) for the same "
            "reason, so that (f), (g) and (h) span update sizes 1, 1/3 and 1/64 under the same decay."),
]}
"""The readings of the study: (a)-(e) as the study was first planned, then (f), which the
first 8x8 results pointed to, and (g), (h), which (f)'s 8x8 results pointed to. (b) is the literal
template in both its update and its epsilon decay; its batched partner on the short budget is (g).
A target network with per-update decay ((e) with (f)'s decay) is left out to bound the cost: (e) against
(d) measures what a target network changes; were (h) the closest reading at 8x8, it would be the next to add."""

BASELINE_READING = "a"
"""The study's baseline reading, always trained on 16x16: the kit's paper profile before the study. (The
paper profile now uses (g), the reading the study's verdict names closest to the paper's curves over both
sizes; notebook 02 says why.)"""
PROFILE_READING = "g"
"""The one place naming the reading of the ``paper`` profile: notebook 02's parameter defaults are this
reading's fields and the profile overrides none of them (``tests/test_study.py`` holds both to it).
:class:`~hsp_lib.rl.agent.DQNConfig`'s own defaults stay the paper's printed values with reading (a)'s
open choices: changing them would change what every config built from defaults trains to. (g) is the
reading the study's verdict names closest to the paper's curves over both sizes, by a rule committed
after the first 16x16 seeds of (g) were in: a choice made after seeing results. Notebook 02 gives the
numbers."""
STAGES = ("8x8", "8x8-short", "16x16")
ALGORITHMS = {"8x8": ("dqn", "hsp-dqn"), "8x8-short": ("dqn", "hsp-dqn"), "16x16": ("dqn", "hsp-dqn", "hsp-gated")}


@dataclass(frozen=True)
class Variant:
    """One change to the profile's reading, trained beside its reference cell (the same reading unchanged)."""

    fields: Mapping[str, Any]
    """The :class:`DQNConfig` values it changes (run folders spell them out: ``init=keras``)."""
    name: str
    """What the variant is, in a few words."""
    argument: str
    """Why it is trained: the question it answers."""

    @property
    def key(self) -> str:
        """The variant's part of a run folder's name, ``field=value[,field=value]``."""
        return ",".join(f"{k}={format_value(v)}" for k, v in self.fields.items())


VARIANTS: dict[str, Variant] = {v.key: v for v in [
    Variant({"eps_resets": "schedule"}, "DQN with HSP's epsilon resets",
            "Uniform starts, epsilon raised to 0.8 at the episodes where the paper's HSP schedule opens a level "
            "(501, 1001, 2001, ...): the factorial cell that gives DQN HSP-DQN's bursts of re-exploration."),
    Variant({"eps_resets": "none"}, "HSP-DQN without epsilon resets",
            "HSP's start curriculum with epsilon left to decay: the factorial cell that keeps the curriculum and "
            "drops the re-exploration."),
    Variant({"eps_min": 0.01}, "epsilon floor 0.01 (the Keras template's)",
            "The paper prints a floor of 0.001; the Keras DQN template it follows has 0.01. Under per-update decay "
            "DQN sits at the floor from about episode 300, so the floor sets how much it explores afterwards."),
    Variant({"init": "keras"}, "Keras initialisation (Glorot-uniform weights, zero biases)",
            "The template's Dense layers start from Glorot-uniform weights and zero biases, not torch's default; "
            "the starting Q-values decide the greedy policy of a DQN that has stopped exploring."),
    Variant({"rms_eps_in_sqrt": True}, "RMSprop epsilon inside the square root (tf.keras 2.11+ and Keras 3)",
            "With eps 0.01 inside the square root the largest step is ten times smaller than with torch's placement."),
    Variant({"update_on_last_step": False}, "no update on the step that ends an episode (the template's loop)",
            "The template breaks out of its loop on done before replay(): one update (and one epsilon decay) "
            "fewer per episode, and never one right after the goal's reward entered the memory."),
]}
"""The changes to the profile's reading that the variant stages train (:data:`VARIANT_STAGES`)."""
TEMPLATE_VARIANTS = ("init=keras", "rms_eps_in_sqrt=True", "update_on_last_step=False")
"""The Keras template's choices that the kit's update makes otherwise, screened on 8x8 first."""
ALWAYS_CARRIED = ("init=keras",)
"""Template variants trained on 16x16 whatever the 8x8 screen says."""
FACTORIAL_STAGE = "16x16-factorial"
"""The mechanism's 2x2 factorial on 16x16 under the profile's reading: {uniform starts, HSP curriculum} x
{epsilon reset to ``eps_level`` at HSP's level changes, no reset}. Its two corner cells are the 16x16
stage's DQN and HSP-DQN; this stage trains the two others, DQN with the paper schedule's resets
(``eps_resets="schedule"``) and HSP-DQN without resets (``eps_resets="none"``)."""
FACTORIAL_RESETS = {"dqn": "schedule", "hsp-dqn": "none"}
SCREEN_STAGE = "8x8-template"
"""The template choices (:data:`TEMPLATE_VARIANTS`) x {DQN, HSP-DQN} on 8x8, the paper's 3000 episodes; the
reference cells are the 8x8 stage's runs of the profile's reading."""
CHOICES_STAGE = "16x16-choices"
"""On 16x16, beside the 16x16 stage's cells of the profile's reading: the epsilon floor 0.01 and every
template variant the 8x8 screen cannot rule out (:func:`~hsp_lib.rl.study.analysis.template_screen`),
always the initialisation."""
RESETS_A_STAGE = "16x16-a-resets"
"""The epsilon choice's conditional cell on 16x16: DQN with the paper schedule's epsilon resets
(``eps_resets="schedule"``) under the baseline reading (a), per-episode decay, beside the 16x16 stage's (a)
DQN. With the factorial's cell of the same change under the profile's reading it says whether the resets'
effect on DQN depends on the epsilon reading. Added to the plan after the factorial's DQN-with-resets cell
had 6 of its 10 seeds (resets alone for DQN +40.0 points [+8.1, +67.5], p = 0.047): the issue's condition
"if the factorial shows resets matter" was read then, so the cell is a choice made after seeing results
(the provenance table dates it)."""
VARIANT_STAGES = (FACTORIAL_STAGE, SCREEN_STAGE, CHOICES_STAGE, RESETS_A_STAGE)
"""Stages of variants of a reading, each cell compared with its reference cell."""
ALGORITHMS.update({stage: ("dqn", "hsp-dqn") for stage in VARIANT_STAGES})
ALGORITHMS[RESETS_A_STAGE] = ("dqn",)
VARIANT_READING = {RESETS_A_STAGE: BASELINE_READING}
"""The reading a variant stage changes, where it is not :data:`PROFILE_READING`."""


@dataclass
class StudyPlan:
    """What the study trains: readings, seeds and budgets per stage (the notebook's parameters)."""

    readings_8: tuple[str, ...] = ("f", "a", "c", "g", "h", "d", "e")
    """Readings trained at full budget on 8x8, in this order (the per-update readings (f), (g), (h) before
    (d) and (e): they are the live question; the runs of (a) and (c) trained before (f) existed are archived
    under ``results/study/archive/``)."""
    seeds_8: int = 10
    """Seeds per 8x8 reading and algorithm (seeds 0 .. n-1)."""
    episodes_8: int = 3000
    """8x8 training episodes (the paper's)."""
    literal_reading: str = "b"
    """The expensive literal Keras reading, trained on the short budget only ('' to leave it out)."""
    literal_partner: str = "g"
    """The reading trained beside it on the same short budget (its cheap batched counterpart, same decay)."""
    literal_seeds: int = 5
    """Seeds of the short-budget stage."""
    literal_episodes: int = 1000
    """Episodes of the short-budget stage."""
    seeds_16: int = 5
    """Seeds per 16x16 cell at first."""
    seeds_16_max: int = 10
    """Seeds of a 16x16 cell whose interval is still wider than +-``ci_halfwidth_16`` after ``seeds_16``."""
    episodes_16: int = 8000
    """16x16 training episodes (the paper's)."""
    ci_halfwidth_16: float = 10.0
    """Half-width (points of greedy success) above which a 16x16 cell gets more seeds."""
    min_readings_16: int = 2
    """At least this many readings on 16x16 (the baseline (a) always among them)."""
    rule_out_margin_floors: float = 1.0
    """How much farther from the paper than the closest reading a reading must be to be ruled out, in units
    of the closest reading's seed-to-seed floor (``floor_pts`` of :func:`distance_table`): the paper's
    tables are one run, so a difference smaller than the gap between two runs says nothing about the
    reading (0: any difference whose interval lies above 0 rules out)."""
    factorial_seeds: int = 10
    """Seeds of each new cell of the factorial stage (:data:`FACTORIAL_STAGE`)."""
    resets_a_seeds: int = 10
    """Seeds of the conditional cell (a) DQN with HSP's resets (:data:`RESETS_A_STAGE`)."""
    profile_seeds_16: Mapping[str, int] = field(default_factory=lambda: {"dqn": 20, "hsp-dqn": 10})
    """Seeds of the 16x16 cells of the profile's reading (at least; more if their interval asks for it):
    the cells the verdict rests on."""
    screen_seeds: int = 10
    """Seeds of each cell of the 8x8 template screen (:data:`SCREEN_STAGE`)."""
    screen_margin: float = 5.0
    """The 8x8 screen rules a template variant out when, for DQN and HSP-DQN, the 95% intervals of its
    difference from the reference cell in greedy success and in mean training success over the paper's
    blocks both lie within +-this many points."""
    choices_seeds: Mapping[str, int] = field(default_factory=lambda: {"dqn": 10, "hsp-dqn": 5})
    """Seeds of each 16x16 cell of a carried template variant (:data:`CHOICES_STAGE`)."""
    floor_seeds: int = 10
    """Seeds of each 16x16 cell of the epsilon floor 0.01 (DQN and HSP-DQN)."""
    readings_16: tuple[str, ...] | None = None
    """Fix the 16x16 readings instead of choosing them from the 8x8 results (None: choose)."""
    base: dict[str, Any] = field(default_factory=lambda: {"checkpoint_every": 250})
    """Other :class:`DQNConfig` fields for every run (e.g. ``checkpoint_every``)."""

    def __post_init__(self) -> None:
        named = [(n, k) for n in ("readings_8", "readings_16") for k in getattr(self, n) or ()]
        named += [(n, getattr(self, n)) for n in ("literal_reading", "literal_partner") if getattr(self, n)]
        for name, key in named:
            if key not in READINGS:
                raise ValueError(f"study plan: {name}: unknown reading {key!r} (readings: {', '.join(READINGS)})")
        if BASELINE_READING not in self.readings_8:
            raise ValueError(f"study plan: readings_8 must include the baseline reading {BASELINE_READING!r}")
        for name in ("seeds_8", "episodes_8", "literal_seeds", "literal_episodes", "seeds_16", "seeds_16_max", "factorial_seeds",
                     "resets_a_seeds", "episodes_16", "min_readings_16", "screen_seeds", "floor_seeds"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"study plan: {name} must be a positive integer, got {v!r}")
        if isinstance(self.rule_out_margin_floors, bool) or not isinstance(self.rule_out_margin_floors, (int, float)) \
                or not 0 <= self.rule_out_margin_floors < float("inf"):
            raise ValueError(f"study plan: rule_out_margin_floors must be a finite number >= 0, got {self.rule_out_margin_floors!r}")
        for name in ("profile_seeds_16", "choices_seeds"):
            for algo, v in dict(getattr(self, name)).items():
                if algo not in ("dqn", "hsp-dqn", "hsp-gated") or isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ValueError(f"study plan: {name}: {algo!r}: {v!r} (expected an algorithm and a positive integer)")
        if isinstance(self.screen_margin, bool) or not isinstance(self.screen_margin, (int, float)) or not 0 < self.screen_margin < 100:
            raise ValueError(f"study plan: screen_margin must be a number of points in (0, 100), got {self.screen_margin!r}")
        if self.seeds_16_max < self.seeds_16:
            raise ValueError(f"study plan: seeds_16_max ({self.seeds_16_max}) is below seeds_16 ({self.seeds_16})")
        bad = [k for k in self.base if k not in DQNConfig.__dataclass_fields__ or k in ("size", "algorithm", "seed",
                                                                                        "n_episodes")]
        if bad:
            raise ValueError(f"study plan: base: {bad[0]!r} is not a DQNConfig field a plan may fix")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class StudyError(RuntimeError):
    """A study folder that cannot be used as it is."""


# ----------------------------------------------------------------------------- the runs
def run_name(stage: str, reading: str, cfg: DQNConfig) -> str:
    """``8x8/a/8x8/dqn/seed3``: stage, reading, then the run folder's own ``size/algorithm/seed`` naming."""
    return config_run_name(cfg, prefix=f"{stage}/{reading}")


def make_config(reading: str, size: int, algorithm: str, seed: int, episodes: int,
                base: Mapping[str, Any] | None = None) -> DQNConfig:
    """The :class:`DQNConfig` of one run: paper values, then the plan's ``base``, then the reading."""
    d: dict[str, Any] = dict(base or {})
    d.update(READINGS[reading].fields)
    d.update(size=size, algorithm=algorithm, seed=seed, n_episodes=episodes)
    return DQNConfig.from_dict(d, source=f"reading {reading}")


def stage_runs(plan: StudyPlan, stage: str, readings: Sequence[str] | None = None,
               seeds: Mapping[tuple[str, str], int] | None = None) -> dict[str, DQNConfig]:
    """The runs of one stage, ``name -> DQNConfig``, reading by reading (the order they train in).

    ``readings`` (16x16 only: the readings to train; default ``plan.readings_16`` or an error) and
    ``seeds`` (per ``(reading, algorithm)``, the number of seeds; default the plan's) override the plan.
    """
    if stage == "8x8":
        size, eps, keys, n = 8, plan.episodes_8, list(plan.readings_8), plan.seeds_8
    elif stage == "8x8-short":
        size, eps, n = 8, plan.literal_episodes, plan.literal_seeds
        keys = [k for k in (plan.literal_reading, plan.literal_partner) if k]
    elif stage in VARIANT_STAGES:
        return variant_runs(plan, stage)
    elif stage == "16x16":
        size, eps, n = 16, plan.episodes_16, plan.seeds_16
        chosen = readings if readings is not None else plan.readings_16
        if chosen is None:
            raise StudyError("16x16 stage: no readings given (choose them with choose_readings_16 from the 8x8 results)")
        keys = list(chosen)
    else:
        raise ValueError(f"unknown stage {stage!r} (stages: {', '.join((*STAGES, *VARIANT_STAGES))})")
    runs: dict[str, DQNConfig] = {}
    for key in keys:
        for algo in ALGORITHMS[stage]:
            for seed in range((seeds or {}).get((key, algo), n)):
                cfg = make_config(key, size, algo, seed, eps, plan.base)
                runs[run_name(stage, key, cfg)] = cfg
    return runs


def variant_of(name: str) -> str:
    """The variant part of a study run's name (``""`` for a run of a reading unchanged):
    ``16x16-factorial/g/16x16/dqn/eps_resets=schedule/seed0`` -> ``eps_resets=schedule``."""
    parts = name.split("/")
    return parts[4] if len(parts) == 6 else ""


def variant_cells(plan: StudyPlan, stage: str, carried: Sequence[str] = ()) -> list[tuple[str, str, int]]:
    """The cells of a variant stage as ``(algorithm, variant key, seeds)``; ``carried`` (the 16x16 choices
    stage): the template variants the 8x8 screen did not rule out (:data:`ALWAYS_CARRIED` are added)."""
    if stage == FACTORIAL_STAGE:
        return [(algo, f"eps_resets={resets}", plan.factorial_seeds) for algo, resets in FACTORIAL_RESETS.items()]
    if stage == SCREEN_STAGE:
        return [(algo, v, plan.screen_seeds) for v in TEMPLATE_VARIANTS for algo in ALGORITHMS[stage]]
    if stage == CHOICES_STAGE:
        unknown = [v for v in carried if v not in TEMPLATE_VARIANTS]
        if unknown:
            raise StudyError(f"16x16 choices: {unknown[0]!r} is not a template variant ({', '.join(TEMPLATE_VARIANTS)})")
        keys = [v for v in TEMPLATE_VARIANTS if v in carried or v in ALWAYS_CARRIED]
        cells = [(algo, "eps_min=0.01", plan.floor_seeds) for algo in ALGORITHMS[stage]]
        return cells + [(algo, v, dict(plan.choices_seeds)[algo]) for v in keys for algo in ALGORITHMS[stage]]
    if stage == RESETS_A_STAGE:
        return [("dqn", "eps_resets=schedule", plan.resets_a_seeds)]
    raise ValueError(f"{stage!r} is not a variant stage ({', '.join(VARIANT_STAGES)})")


def variant_runs(plan: StudyPlan, stage: str, carried: Sequence[str] = ()) -> dict[str, DQNConfig]:
    """The runs of a variant stage: ``<stage>/<reading>/<size>/<algorithm>/<variant>/seed<k>``, the reading
    the profile's (:data:`PROFILE_READING`) unless :data:`VARIANT_READING` names another."""
    size, episodes = (8, plan.episodes_8) if stage == SCREEN_STAGE else (16, plan.episodes_16)
    reading = VARIANT_READING.get(stage, PROFILE_READING)
    runs: dict[str, DQNConfig] = {}
    for algo, key, n in variant_cells(plan, stage, carried):
        fields = VARIANTS[key].fields
        for seed in range(n):
            cfg = make_config(reading, size, algo, seed, episodes, {**plan.base, **fields})
            runs[config_run_name(cfg, list(fields), prefix=f"{stage}/{reading}")] = cfg
    return runs


def require_runs(finished: Sequence[str], root: str | Path, train: bool) -> None:
    """A :class:`StudyError` naming ``root`` when there is nothing to analyse: no finished run there and no
    training asked for (a results folder given without the study's runs beside it, or a mistyped root)."""
    if not finished and not train:
        raise StudyError(f"study_root {str(root)!r}: no finished study run there, and train is false (this "
                         "profile analyses committed runs): point study_root at them (the committed ones are in "
                         "results/study/runs) or set train to true")


def finished_runs(plan: StudyPlan, stage: str, readings: Sequence[str], root: str | Path) -> dict[str, DQNConfig]:
    """The finished runs of ``readings`` in ``stage`` (up to the most seeds the plan ever gives a cell), and
    nothing else: for readings the plan no longer trains there (a 16x16 reading that later 8x8 results
    rule out), whose finished runs are still evidence and are analysed, never silently dropped."""
    n = max(plan.seeds_16_max, plan.seeds_16) if stage == "16x16" else None
    seeds = {(r, a): max(n, dict(plan.profile_seeds_16).get(a, 0) if r == PROFILE_READING else 0)
             for r in readings for a in ALGORITHMS[stage]} if n else None
    runs = stage_runs(plan, stage, list(readings), seeds=seeds) if readings else {}
    done, _ = split_runs(runs, root)
    return {name: runs[name] for name in done}


def train(runs: Mapping[str, DQNConfig], root: str | Path, workers: int | None = 1, address: str | None = None,
          population: int | None = 1, progress: bool = True, max_runs: int | None = None,
          balanced: bool = True, device: str = "cpu") -> list[str]:
    """Train the open runs (reading by reading, through the sweep), skipping finished ones; the runs trained.

    ``workers``: CPUs of the local Ray (None: all), or the cap on a cluster at ``address``. ``population``:
    runs trained together in one task (default 1: on a CPU a population saves processes, not compute, and
    its finished members keep costing until its last one ends; the study's runs differ in length by more
    than 2x, so one run per task is cheapest: ``bench/population_tail.py``). ``balanced`` (default): the
    open runs train in waves, one seed at a time across the cells (every cell's seed 0, then every cell's
    seed 1, ...), so a study stopped half way has balanced cells; each wave waits for its longest run, which
    leaves workers idle when there are more workers than cells. ``balanced=False``: one sweep over all open
    runs, longest first (the shortest total time on many workers). ``max_runs``: train at most this many open
    runs (in that order) and return, for a study that is spread over sessions.
    ``device``: ``"cuda"`` trains each population on a GPU (one GPU per task; ``population`` None then
    splits each reading's runs into one population per GPU slot, see :mod:`hsp_lib.rl.sweep`).
    """
    from .. import sweep

    sweep.check_device(device, 0, address)  # before anything starts
    root = Path(root)
    _, todo = split_runs(runs, root)
    if balanced:
        todo = sorted(todo, key=lambda n: runs[n].seed)  # seed by seed across the cells
    if max_runs is not None:
        todo = todo[:max_runs]
    if not todo:
        return []
    waves: dict[int, dict[str, dict[str, DQNConfig]]] = {}
    for name in todo:
        wave = waves.setdefault(runs[name].seed if balanced else 0, {})
        wave.setdefault(name.rsplit("/", 3)[0], {})[name] = runs[name]  # stage/reading
    trained: list[str] = []
    with sweep.ray_session(address, workers):  # one Ray for every wave
        for wave in waves.values():
            for group in wave.values():
                result = sweep.run(group, root, address=address, cpus=workers, population=population,
                                   progress=progress, table_name=None, device=device)
                trained += result.trained
    return trained

