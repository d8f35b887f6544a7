"""``experiments``: the paper's grid (reward x method x seeds) and our ablations, then the report.

Every run is one ``train --transport inproc`` process (one core each, ``--jobs`` at a time),
followed by its final evaluations: the greedy policy on 100 fresh goals at the precision
ladder 0.01/0.02/0.05/0.10 (and its own e_m), once on the kinematic arm and once on the
dynamic arm with sensor noise and actuation latency (our stand-in for the paper's real
robot; see ``REAL_ROBOT_STANDIN``). Finished runs are never redone: a run folder with its
summary and both evaluations is skipped, one with only a checkpoint is resumed, so the same
command continues an interrupted grid, to the same result (``RESUME_SETS``). ``--quick`` is
a ~10 minute first look.

Each finished run is also written as a small record under ``docs/results/runs/`` (committed;
see ``run_records``), and a run missing from ``--root`` whose record is there is restored
rather than retrained, so the grid grows across machines and fresh clones.

``--recipe precise`` runs the same grid on the best recipe found (``train --preset
precise``, per reward): the paper's question asked of a recipe that learns to 2 cm. A run
that another grid already finished with the same training and evaluations (an ablation row
that is also a cell here) is copied, with its provenance, instead of retrained.

Shortened runs (``--epochs`` below the paper's 3000) scale the curriculum's decay length
with them (dense 1000 -> epochs/3, sparse 2500 -> 5 epochs/6), so the schedule keeps its
shape; the report labels such runs.

``--backend ray`` runs every run as a Ray task, on a local Ray or on the cluster at
``--address`` (docs/cluster.md); the run folders, records and report are those of the local
backend. ``experiments tune --space FILE`` searches a recipe with Ray Tune (``tune --help``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from pccl_agent.config import PRESET_EPOCHS, preset_epochs
from pccl_agent.research.grids import (
    EVAL_EPISODES,
    REAL_ROBOT_STANDIN,
    RESUME_SETS,
    RunSpec,
    ablation_grid,
    paper_grid,
)
from pccl_agent.research.ray_options import add_ray_arguments, ray_options
from pccl_agent.research.recipes import ABLATIONS, RECIPES, RETIRED_ROWS
from pccl_agent.research.report import write_report
from pccl_agent.research.run_records import DEFAULT_RECORDS
from pccl_agent.research.scheduler import RETRIES, GridBackend, run_grid
from pccl_msgs_py.exit_codes import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_UNAVAILABLE,
    EXIT_USAGE,
    sigterm_as_interrupt,
)

__all__ = ["REAL_ROBOT_STANDIN", "RESUME_SETS", "RunSpec", "build_parser", "main"]
"""The grid names the help text and the report's prose refer to as ``experiments.NAME``,
importable from here as well as from ``grids``."""


def build_parser() -> argparse.ArgumentParser:
    """The ``experiments`` command line, its help the module's description of the grids."""
    p = argparse.ArgumentParser(
        prog="experiments", description=__doc__, allow_abbrev=False,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Examples:\n  experiments --quick\n  experiments --seeds 10    # the full grid\n"
               "  experiments --recipe precise --seeds 3   # the grid on the best recipe\n"
               "  experiments --grid ablations --epochs 600 --seeds 1\n"
               "  experiments --backend ray --address HEAD:6379 --seeds 10   # on a cluster\n"
               "  experiments tune --space docs/search-spaces/ddpg-lr.yaml  # a recipe search\n"
               "Run it again to continue: finished runs are skipped, unfinished ones resumed."
               "\nExit codes: 0 every run finished, 1 one failed, 2 bad arguments, 3 no Ray "
               "cluster at --address, 130 stopped by SIGINT/SIGTERM (docs/exit-codes.md).")
    p.add_argument("--grid", choices=("paper", "ablations"), default="paper",
                   help="the paper's reward x method grid, or the ablation rows (options "
                        "beyond the paper, one changed config per row; see --list)")
    p.add_argument("--recipe", choices=RECIPES, default="paper",
                   help="the paper grid's training recipe: the paper's own, or a train "
                        "preset's per-reward config (default: %(default)s; a preset runs "
                        f"the epochs it was measured at, {PRESET_EPOCHS}, unless --epochs "
                        "says otherwise)")
    p.add_argument("--no-reuse", action="store_true",
                   help="retrain a run even when an identical finished one exists in another "
                        "grid (by default it is copied, with its provenance)")
    p.add_argument("--list", action="store_true", help="list the ablation rows and exit")
    p.add_argument("--quick", action="store_true",
                   help="a first look in about 10 minutes: 1 seed, 150 epochs")
    p.add_argument("--seeds", type=int, default=None, help="seeds 0..N-1 (paper: 10)")
    p.add_argument("--epochs", type=int, default=None, help="epochs per run (paper: 3000)")
    p.add_argument("--eval-every", type=int, default=None,
                   help="evaluation period in epochs (default: epochs/30, at least 10)")
    p.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES,
                   help="goals of each final evaluation (default %(default)s)")
    p.add_argument("--only", default="", metavar="NAME,...",
                   help="ablations: only these rows (default all)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="runs at a time, one process each (default: the CPU count)")
    p.add_argument("--root", default="runs/experiments", help="where run folders go")
    p.add_argument("--records", default=str(DEFAULT_RECORDS), metavar="DIR",
                   help="committed run records: finished runs are recorded here and "
                        "missing ones restored from here ('' for neither; default "
                        "%(default)s)")
    p.add_argument("--report", default="docs/results", metavar="DIR",
                   help="write the report here when done ('' for none)")
    p.add_argument("--retries", type=int, default=RETRIES, metavar="N",
                   help="more attempts for a run whose process or Ray worker dies, each "
                        "resuming from its checkpoint (default %(default)s)")
    add_ray_arguments(p)
    return p


def _ray_backend(args: argparse.Namespace, root: Path, grid_name: str
                 ) -> tuple[GridBackend | None, int]:
    """Join or start Ray as the arguments say; the backend, or None and the exit status."""
    env, error = ray_options(args, "experiments")
    if error is None and args.shared_root is not None and not Path(args.shared_root).is_absolute():
        error = f"experiments: --shared-root must be an absolute path, got '{args.shared_root}'"
    if error is not None:
        print(error, file=sys.stderr)
        return None, EXIT_USAGE
    from pccl_agent.research.ray_backend import ClusterError, RayBackend, connect

    try:
        print(f"experiments: on {connect(args.address, args.jobs, env or None)}", flush=True)
    except ClusterError as exc:
        print(f"experiments: {exc}", file=sys.stderr)
        return None, EXIT_UNAVAILABLE
    shared = Path(args.shared_root) if args.shared_root else None
    return RayBackend(root / grid_name, args.cpus_per_run, shared), EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run (or continue) the grid the arguments name, then write the report.

    Args:
        argv: The arguments; None for the process's own.

    Returns:
        The exit status: 0 when every run finished, 1 when one failed, 2 for bad arguments,
        130 when stopped by SIGINT or SIGTERM (the running jobs are ended; run it again to
        continue).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["tune"]:
        from pccl_agent.research.tune import main as tune_main

        return tune_main(argv[1:])
    try:
        with sigterm_as_interrupt():
            return _run(argv)
    except KeyboardInterrupt:
        print("experiments: interrupted; run the same command again to continue",
              file=sys.stderr)
        return EXIT_INTERRUPTED


def _run(argv: list[str] | None) -> int:
    """Parse the arguments, run the grid and write the report; the exit status."""
    args = build_parser().parse_args(argv)
    if args.list:
        for name, (reward, curriculum, sets) in ABLATIONS.items():
            retired = " (retired: recorded only)" if name in RETIRED_ROWS else ""
            print(f"{name:44s} {reward:6s} {curriculum:8s} {' '.join(sets) or '(paper)'}"
                  f"{retired}")
        return EXIT_OK

    def pick(value: int | None, default: int) -> int:
        """The flag's value, or the default where it was not given."""
        return default if value is None else value

    if args.recipe != "paper" and args.grid != "paper":
        print("experiments: --recipe is for the paper grid (ablation rows name their own "
              "config)", file=sys.stderr)
        return EXIT_USAGE
    seeds = pick(args.seeds, 1 if args.quick else 10)
    full_epochs = preset_epochs(args.recipe)
    epochs = pick(args.epochs, 150 if args.quick else full_epochs)
    eval_every = pick(args.eval_every, max(10, epochs // 30))
    for name, value in (("--seeds", seeds), ("--epochs", epochs), ("--eval-every", eval_every),
                        ("--jobs", args.jobs), ("--eval-episodes", args.eval_episodes),
                        ("--retries + 1", args.retries + 1)):
        if value < 1:
            print(f"experiments: {name} must be >= 1, got {value}", file=sys.stderr)
            return EXIT_USAGE
    try:
        grid = paper_grid(seeds, epochs, eval_every, args.recipe) if args.grid == "paper" else \
            ablation_grid(seeds, epochs, eval_every,
                          [n for n in args.only.split(",") if n] or None)
    except ValueError as exc:
        print(f"experiments: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.backend == "local" and (args.address or args.shared_root):
        print("experiments: --address and --shared-root are for --backend ray",
              file=sys.stderr)
        return EXIT_USAGE
    root = Path(args.root)
    records = Path(args.records) if args.records else None
    backend = None
    if args.backend == "ray":
        backend, status = _ray_backend(args, root, grid.name)
        if backend is None:
            return status
    try:
        failures = run_grid(grid, root, args.jobs, args.eval_episodes,
                            reuse=not args.no_reuse, records=records, backend=backend,
                            retries=args.retries)
    finally:
        if backend is not None:
            from pccl_agent.research.ray_backend import disconnect

            disconnect()
    for failure in failures:
        print(f"experiments: FAILED {failure}", file=sys.stderr)
    if args.report:
        write_report(root, Path(args.report), records=records)
    return EXIT_FAILED if failures else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
