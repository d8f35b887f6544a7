"""Grid specs: which runs a grid holds and what each is named, shared by runner and report.

A grid is a list of ``RunSpec`` (one ``train`` process each) written under
``<root>/<grid name>/<run name>/``. The paper grid crosses reward x method x seeds on one
recipe; the ablation grid holds one row per changed config (``recipes.ABLATIONS``). Folder
names encode what a grid trained, so the report reads the recipe back from the name
(``parse_paper_grid_name``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from pccl_agent.apps.evaluate import DEFAULT_LADDER
from pccl_agent.config import (  # noqa: F401 - REAL_ROBOT_STANDIN: the grids' stand-in
    PAPER_EPOCHS,
    REAL_ROBOT_STANDIN,
    RETIRED_AT,
    scaled_decay_epochs,
)
from pccl_agent.research.recipes import (
    ABLATIONS,
    RECIPE_REVISIONS,
    RETIRED_ROWS,
    recipe_sets,
    retired_options_of,
)

METHODS = {"ddpg": "none", "pccl": "pccl"}
"""Method -> ``train --curriculum``: the multi-goal DDPG baseline at fixed e_m, and PCCL."""
METHOD_LABEL = {"ddpg": "DDPG (fixed e_m)", "pccl": "PCCL-DDPG"}
"""Method -> the name the report's tables and figures give it."""
REWARDS = ("dense", "sparse")
LADDER = ",".join(f"{e:g}" for e in DEFAULT_LADDER)
"""The precisions every final evaluation reports (``evaluate --ladder``), besides e_m."""
EVAL_EPISODES = 100
RESUME_SETS = ("train.persist_replay=true", "train.checkpoint_every=100")
"""Every grid run saves its replay buffer with each checkpoint, so a run stopped part-way
(the machine going away, a SIGTERM) resumes to the very result an unbroken run gives
(tests/e2e/test_train.py) instead of continuing with an empty buffer. Every 100 epochs, not
10: a paper-grid buffer fills to ~3 M transitions (660 MB, a 1.7 s save in the replay
benchmark, docs/benchmarks.md "Replay persistence"), so its ~30 saves cost under a minute
of a ~35 min run, where every 10 epochs would cost ~10 times that; an interrupt loses at most
100 epochs (~1 min). Neither setting changes what an unbroken run learns. The replay is deleted
once the run completes."""


@dataclass(frozen=True)
class RunSpec:
    """One training run of the grid and the ``train`` arguments that make it."""

    group: str
    """Row of the report: 'dense/pccl', 'sparse/ddpg', or an ablation's name."""
    reward: str
    curriculum: str
    seed: int
    epochs: int
    eval_every: int
    sets: tuple[str, ...] = ()
    """Extra ``--set SECTION.FIELD=VALUE`` items (ablations)."""

    @property
    def name(self) -> str:
        """The run's folder name: its group and seed, so every run of a grid has its own."""
        return f"{self.group.replace('/', '-')}-s{self.seed}"

    def train_args(self, run_dir: Path) -> list[str]:
        """The ``train`` arguments of a fresh run into ``run_dir``, resumable by design.

        Args:
            run_dir: The folder the run writes.

        Returns:
            The argument list after ``python -m pccl_agent.apps.train``.
        """
        decay = scaled_decay_epochs(self.reward, self.epochs)
        # The paper's recipe underneath (train's default preset is another): a spec's
        # recipe is its own sets, whatever train trains without flags.
        args = ["--preset", "paper", "--transport", "inproc", "--reward", self.reward,
                "--curriculum", self.curriculum, "--seed", str(self.seed),
                "--epochs", str(self.epochs), "--eval-every", str(self.eval_every),
                "--decay-epochs", str(decay), "--run-dir", str(run_dir), "--no-progress"]
        for item in (*RESUME_SETS, *self.sets):  # a spec's own sets come last and win
            args += ["--set", item]
        return args


@dataclass
class Grid:
    """A named set of runs, written under ``root/<name>``."""

    name: str
    specs: list[RunSpec] = field(default_factory=list)


def paper_grid(seeds: int, epochs: int, eval_every: int, recipe: str = "paper") -> Grid:
    """Reward {dense, sparse} x method {ddpg, pccl} x seeds 0..seeds-1, on ``recipe``: the
    paper's question (does the curriculum beat the fixed-precision baseline?) asked of the
    paper's recipe, or of one that learns to the precision asked."""
    # Seed-major: an interrupted grid has every cell at its first seeds, not some cells full.
    specs = [RunSpec(f"{reward}/{method}", reward, curriculum, seed, epochs, eval_every,
                     recipe_sets(recipe, reward))
             for seed in range(seeds) for reward in REWARDS
             for method, curriculum in METHODS.items()]
    if recipe == "paper":
        name = "paper" if epochs == PAPER_EPOCHS else f"paper-{epochs}ep"
    else:
        revision = RECIPE_REVISIONS.get(recipe, 1)
        name = f"paper-{recipe}{f'-v{revision}' if revision > 1 else ''}-{epochs}ep"
    return Grid(name, specs)


_PAPER_GRID_NAME = re.compile(
    r"paper(?:-(?P<recipe>[a-z][a-z0-9_]*(?:-(?!v\d*-)[a-z][a-z0-9_]*)*)"
    r"(?:-v(?P<revision>\d+))?)?-(?P<epochs>\d+)ep")


def parse_paper_grid_name(name: str) -> tuple[str, int, int] | None:
    """(recipe, revision, epochs) of a paper grid's folder name as ``paper_grid`` writes it
    ('paper', 'paper-1500ep', 'paper-precise-1500ep', 'paper-precise-v2-1500ep'), or None
    for any other name."""
    if name == "paper":
        return "paper", 1, PAPER_EPOCHS
    match = _PAPER_GRID_NAME.fullmatch(name)
    if match is None:
        return None
    return (match["recipe"] or "paper", int(match["revision"] or 1), int(match["epochs"]))


def grid_recipe(name: str) -> tuple[str | None, bool]:
    """The recipe a paper grid's name says it trained (None for a name ``paper_grid`` does
    not write), and whether that is an earlier revision of the recipe than the code's."""
    parsed = parse_paper_grid_name(name)
    if parsed is None:
        return None, False
    recipe, revision, _ = parsed
    return recipe, revision < RECIPE_REVISIONS.get(recipe, 1)


def ablation_grid(seeds: int, epochs: int, eval_every: int,
                  names: Iterable[str] | None = None) -> Grid:
    """The ablation rows ``names`` (default all of ``recipes.ABLATIONS``) x seeds, so each
    changed config is compared with the others on the same seeds and goals.

    Args:
        seeds: Seeds 0..seeds-1 of every row.
        epochs: Epochs of every run.
        eval_every: Evaluation period of every run, in epochs.
        names: The rows to run, in this order; None or empty for all.

    Returns:
        The grid ``ablations-<epochs>ep``, row-major.

    Raises:
        ValueError: A name is not an ablation row, or is a retired one.
    """
    chosen = list(names) if names else [n for n in ABLATIONS if n not in RETIRED_ROWS]
    unknown = [n for n in chosen if n not in ABLATIONS]
    if unknown:
        raise ValueError(f"unknown ablation(s) {unknown}; known: {sorted(ABLATIONS)}")
    retired = [n for n in chosen if n in RETIRED_ROWS]
    if retired:
        options = sorted({o for n in retired for o in retired_options_of(ABLATIONS[n][2])})
        raise ValueError(f"ablation(s) {retired} set options this code no longer has "
                         f"({', '.join(options)}); their results are in the committed "
                         f"records, the code that ran them at commit {RETIRED_AT}")
    specs = [RunSpec(name, *ABLATIONS[name][:2], seed, epochs, eval_every, ABLATIONS[name][2])
             for name in chosen for seed in range(seeds)]
    return Grid(f"ablations-{epochs}ep", specs)
