"""``experiments tune``: a recipe search with Ray Tune, Optuna sampling, ASHA stopping.

Every trial is one ``train --transport inproc`` process of ``--preset`` with the trial's
values as ``--set`` items; the trainer's evaluation success (``eval_success`` in its
metrics.csv, every ``--eval-every`` epochs) goes to Tune as it appears, so ASHA stops the
trials that are behind at each rung and Optuna samples the next from what came back. The
best trial that ran its full length (by its last evaluation) is written as a config file
that ``train --config FILE`` trains as is (every field resolved; no seed, no run folder).

The space is YAML, one dotted config field a line, each with one distribution::

    ddpg.actor_lr: {loguniform: [1.0e-4, 1.0e-3]}
    ddpg.batch_size: {choice: [128, 256, 512]}
    replay.her_k: {randint: [2, 9]}       # 2..8
    ddpg.tau: {uniform: [0.01, 0.1]}

The trials' table goes to ``<report>/searches/<name>/trials.json`` beside the preset, and
the report (``make report``) shows it.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from pccl_agent.apps.train import build_parser as train_parser
from pccl_agent.apps.train import resolve_config
from pccl_agent.config import (
    PRESETS,
    ConfigError,
    ExperimentConfig,
    preset_epochs,
    scaled_decay_epochs,
)
from pccl_agent.research.ray_options import add_ray_arguments, ray_options
from pccl_agent.research.run_records import DEFAULT_RECORDS
from pccl_agent.research.search_report import SEARCHES
from pccl_msgs_py.exit_codes import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_UNAVAILABLE,
    EXIT_USAGE,
    sigterm_as_interrupt,
)

DISTRIBUTIONS = {"loguniform": 2, "uniform": 2, "randint": 2, "choice": None}
"""Distribution -> its argument count (None: a list of any length), as Tune names them."""
METRIC = "eval_success"


def load_space(path: Path) -> dict[str, tuple[str, list[Any]]]:
    """The search space in ``path``: dotted field -> (distribution, arguments); ValueError
    with a one-line reason for anything else (unknown field, distribution or bounds)."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read the search space: "
                         f"{' '.join(str(exc).split())}") from exc
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{path}: expected a mapping of SECTION.FIELD: {{DISTRIBUTION: "
                         f"[ARGS]}}, e.g. 'ddpg.actor_lr: {{loguniform: [1.0e-4, 1.0e-3]}}'")
    config = ExperimentConfig()
    space = {}
    for key, spec in data.items():
        section, dot, field = str(key).partition(".")
        if not dot or not hasattr(getattr(config, section, None), field):
            raise ValueError(f"{path}: '{key}' is not a config field (SECTION.FIELD, as "
                             "`train --print-config` shows them)")
        if not isinstance(spec, dict) or len(spec) != 1:
            raise ValueError(f"{path}: {key}: expected one distribution of "
                             f"{sorted(DISTRIBUTIONS)}, got {spec!r}")
        (kind, args), = spec.items()
        if kind not in DISTRIBUTIONS:
            raise ValueError(f"{path}: {key}: unknown distribution '{kind}'; known: "
                             f"{sorted(DISTRIBUTIONS)}")
        if not isinstance(args, list) or not args or (
                DISTRIBUTIONS[kind] is not None and len(args) != DISTRIBUTIONS[kind]):
            raise ValueError(f"{path}: {key}: {kind} takes a list of "
                             f"{DISTRIBUTIONS[kind] or 'choices'}, got {args!r}")
        if kind != "choice":
            try:  # YAML reads 1e-4 (no dot) as a string
                args = [int(a) if kind == "randint" else float(a) for a in args]
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path}: {key}: {kind} bounds must be numbers, got "
                                 f"{args!r}") from exc
            if not args[0] < args[1] or (kind == "loguniform" and args[0] <= 0):
                raise ValueError(f"{path}: {key}: {kind} needs low < high"
                                 f"{' and low > 0' if kind == 'loguniform' else ''}, "
                                 f"got {args}")
        space[str(key)] = (kind, args)
    return space


def set_items(config: dict[str, Any]) -> list[str]:
    """A trial's values as ``--set SECTION.FIELD=VALUE`` arguments (YAML-typed)."""
    out = []
    for key, value in config.items():
        plain = value.item() if hasattr(value, "item") else value  # numpy scalars
        out += ["--set", f"{key}={yaml.safe_dump(plain).splitlines()[0]}"]
    return out


def eval_rows(metrics: Path, seen: int) -> list[tuple[int, float]]:
    """(epochs done, eval_success) of the evaluations in metrics.csv after the first
    ``seen``; a line still being written is left for the next look."""
    if not metrics.exists():
        return []
    text = metrics.read_text()
    complete = text[:text.rfind("\n") + 1]
    rows = [(int(r["epoch"]) + 1, float(r[METRIC]))
            for r in csv.DictReader(complete.splitlines()) if r.get(METRIC)]
    return rows[seen:]


def trial(config: dict[str, Any], base_args: list[str], scratch: str | None = None) -> None:
    """One trial (the Tune trainable): train with the trial's values, reporting each
    evaluation to Tune as the trainer writes it. The process is killed with the trial
    when ASHA stops it; its folder is removed either way."""
    from ray import tune

    from pccl_agent.research.ray_backend import _die_with_parent

    run_dir = Path(tempfile.mkdtemp(prefix="pccl-trial-", dir=scratch))
    command = [sys.executable, "-m", "pccl_agent.apps.train", *base_args,
               "--run-dir", str(run_dir), *set_items(config)]
    log = (run_dir.parent / f"{run_dir.name}.log").open("w")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env,
                            preexec_fn=_die_with_parent)
    seen = 0
    try:
        while True:
            ended = proc.poll() is not None
            for epochs, success in eval_rows(run_dir / "metrics.csv", seen):
                tune.report({METRIC: success, "epoch": epochs})
                seen += 1
            if ended:
                break
            time.sleep(0.5)
        if proc.returncode != 0:
            log.flush()
            tail = Path(log.name).read_text().strip().splitlines()[-3:]
            raise RuntimeError(f"train exited with code {proc.returncode}: "
                               + " | ".join(tail))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
        Path(log.name).unlink(missing_ok=True)
        shutil.rmtree(run_dir, ignore_errors=True)


def build_parser() -> argparse.ArgumentParser:
    """The ``experiments tune`` command line."""
    p = argparse.ArgumentParser(
        prog="experiments tune", description=__doc__, allow_abbrev=False,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Examples:\n  experiments tune --space docs/search-spaces/ddpg-lr.yaml "
               "--trials 20\n  experiments tune --space S.yaml --address HEAD:6379 "
               "--epochs 600 --trials 100\nExit codes: 0 a preset was written, 1 no trial "
               "finished, 2 bad arguments or space, 3 no Ray cluster at --address, 130 "
               "interrupted (docs/exit-codes.md).")
    p.add_argument("--space", required=True, metavar="FILE.yaml",
                   help="the search space: SECTION.FIELD: {loguniform|uniform|randint|"
                        "choice: [...]} per line")
    p.add_argument("--trials", type=int, default=20, help="trials to sample (default "
                                                          "%(default)s)")
    p.add_argument("--name", default=None, help="the search's name (default: the space "
                                                "file's name)")
    p.add_argument("--preset", choices=sorted(PRESETS), default="precise",
                   help="the recipe the trials change (default %(default)s)")
    p.add_argument("--reward", choices=("dense", "sparse"), default="dense")
    p.add_argument("--curriculum", default="pccl", help="train --curriculum (default "
                                                        "%(default)s)")
    p.add_argument("--epochs", type=int, default=None,
                   help="a full trial's epochs, ASHA's max_t (default: the preset's own)")
    p.add_argument("--eval-every", type=int, default=None,
                   help="epochs between evaluations, ASHA's rungs (default epochs/30, at "
                        "least 10)")
    p.add_argument("--grace", type=int, default=None,
                   help="epochs every trial gets before ASHA may stop it (default: a "
                        "sixth of --epochs, at least one evaluation)")
    p.add_argument("--reduction-factor", type=float, default=3.0,
                   help="ASHA keeps the best 1/N at each rung (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial, and "
                                                       "Optuna's")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="a fixed override for every trial, e.g. train.eval_goals=20")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="CPUs of the local Ray started without --address")
    p.add_argument("--root", default="runs/tune", help="Tune's own files go under "
                                                       "ROOT/NAME (default %(default)s)")
    p.add_argument("--report", default="docs/results", metavar="DIR",
                   help="the trials table and preset go to DIR/searches/NAME/ and the "
                        "report DIR/README.md is rebuilt ('' for neither)")
    p.add_argument("--grids", default="runs/experiments", metavar="DIR",
                   help="the experiments' run folders the rebuilt report reads")
    p.add_argument("--records", default=str(DEFAULT_RECORDS), metavar="DIR",
                   help="the run records the rebuilt report reads ('' for none)")
    p.add_argument("--preset-out", default=None, metavar="FILE.yaml",
                   help="write the best config here too")
    add_ray_arguments(p, backend=False)
    return p


def base_arguments(args: argparse.Namespace, eval_every: int) -> list[str]:
    """The ``train`` arguments every trial shares (its values and folder come on top)."""
    base = ["--preset", args.preset, "--transport", "inproc", "--reward", args.reward,
            "--curriculum", args.curriculum, "--seed", str(args.seed), "--epochs",
            str(args.epochs), "--eval-every", str(eval_every), "--no-progress",
            # the curriculum keeps its shape over a shortened run, as in the grids
            "--decay-epochs", str(scaled_decay_epochs(args.reward, args.epochs))]
    for item in args.set:
        base += ["--set", item]
    return base


def preset_text(base_args: list[str], config: dict[str, Any], header: str) -> str:
    """The whole resolved config of a trial as a ``train --config`` file, without the
    fields that belong to one run (its folder and seed)."""
    resolved = resolve_config(train_parser().parse_args(
        [*base_args, *set_items(config)])).to_dict()
    for field in ("run_dir", "seed"):
        resolved["train"].pop(field, None)
    return header + yaml.safe_dump(resolved, sort_keys=False)


def main(argv: list[str] | None = None) -> int:
    """Run the search the arguments describe; the exit status (module docstring)."""
    try:
        with sigterm_as_interrupt():
            return _run(argv)
    except KeyboardInterrupt:
        print("experiments tune: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _check(args: argparse.Namespace) -> tuple[dict | None, int, int, str | None]:
    """The space, evaluation period and ASHA grace, or an error line for bad input."""
    if args.epochs is None:
        args.epochs = preset_epochs(args.preset)
    for name, value in (("--trials", args.trials), ("--epochs", args.epochs),
                        ("--jobs", args.jobs)):
        if value < 1:
            return None, 0, 0, f"{name} must be >= 1, got {value}"
    eval_every = args.eval_every or max(10, args.epochs // 30)
    grace = args.grace or max(eval_every, args.epochs // 6)
    if eval_every < 1 or not 0 < grace <= args.epochs or args.reduction_factor <= 1:
        return None, 0, 0, ("need --eval-every >= 1, 0 < --grace <= --epochs and "
                            "--reduction-factor > 1")
    try:
        space = load_space(Path(args.space))
        train_parser().parse_args(base_arguments(args, eval_every))
        resolve_config(train_parser().parse_args(base_arguments(args, eval_every)))
    except (ValueError, ConfigError) as exc:
        return None, 0, 0, str(exc)
    return space, eval_every, grace, None


def _run(argv: list[str] | None) -> int:
    """Parse, check, search, write; the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.command = "python -m pccl_agent.research.experiments tune " + shlex.join(argv)
    space, eval_every, grace, error = _check(args)
    env, ray_error = ray_options(args, "experiments tune")
    if error is not None or ray_error is not None:
        print(ray_error or f"experiments tune: {error}", file=sys.stderr)
        return EXIT_USAGE
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    from pccl_agent.research.ray_backend import ClusterError, connect, disconnect

    try:
        cluster = connect(args.address, args.jobs, env or None)
    except ClusterError as exc:
        print(f"experiments tune: {exc}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    name = args.name or Path(args.space).stem
    base = base_arguments(args, eval_every)
    print(f"experiments tune: {name}: {args.trials} trials on {cluster}", flush=True)
    kinds = {"loguniform": tune.loguniform, "uniform": tune.uniform,
             "randint": tune.randint, "choice": tune.choice}
    param_space = {key: kinds[kind](args_) if kind == "choice" else kinds[kind](*args_)
                   for key, (kind, args_) in space.items()}
    trainable = tune.with_resources(tune.with_parameters(trial, base_args=base),
                                    {"cpu": args.cpus_per_run})
    tuner = tune.Tuner(
        trainable, param_space=param_space,
        tune_config=tune.TuneConfig(
            metric=METRIC, mode="max", num_samples=args.trials,
            search_alg=OptunaSearch(seed=args.seed),
            scheduler=ASHAScheduler(time_attr="epoch", max_t=args.epochs,
                                    grace_period=grace,
                                    reduction_factor=args.reduction_factor)),
        run_config=tune.RunConfig(name=name, storage_path=str(Path(args.root).resolve()),
                                  verbose=1))
    t0 = time.monotonic()
    # Ray Tune installs its own SIGINT/SIGTERM handlers for the search and leaves them
    # behind; put back what the caller had, so Ctrl-C means the same after a search as before.
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        results = tuner.fit()
        search = summarize(results, args, name, space, eval_every, grace, cluster,
                           time.monotonic() - t0)
    finally:
        disconnect()
        for sig, handler in handlers.items():
            if handler is not None:
                signal.signal(sig, handler)
    return write_search(search, args, base)


def summarize(results: Any, args: argparse.Namespace, name: str, space: dict,
              eval_every: int, grace: int, cluster: str, wall_s: float) -> dict[str, Any]:
    """The search as plain data: its settings and each trial, best first."""
    trials = []
    for i, result in enumerate(results):
        history = result.metrics_dataframe
        successes = [] if history is None or METRIC not in history else \
            [float(x) for x in history[METRIC].dropna()]
        epochs = int(result.metrics.get("epoch", 0) or 0) if result.metrics else 0
        ended = "error" if result.error else (
            "full length" if epochs >= args.epochs else "stopped by ASHA")
        trials.append({"id": i, "config": {k: (v.item() if hasattr(v, "item") else v)
                                           for k, v in result.config.items()},
                       "last": successes[-1] if successes else None,
                       "best": max(successes) if successes else None, "epochs": epochs,
                       "ended": ended, "error": str(result.error) if result.error else None})
    full = [t for t in trials if t["ended"] == "full length" and t["last"] is not None]
    trials.sort(key=lambda t: (t["ended"] != "full length", -(t["last"] or 0.0)))
    best = max(full, key=lambda t: t["last"])["id"] if full else None
    return {"name": name, "space_file": args.space, "space": {k: {kind: a} for k, (kind, a)
                                                              in space.items()},
            "base": {"preset": args.preset, "reward": args.reward,
                     "curriculum": args.curriculum, "epochs": args.epochs,
                     "eval_every": eval_every, "seed": args.seed, "sets": args.set},
            "asha": {"grace_period": grace, "reduction_factor": args.reduction_factor},
            "metric": METRIC, "trials": trials, "best": best, "cluster": cluster,
            "wall_s": wall_s,
            "command": args.command}


def write_search(search: dict[str, Any], args: argparse.Namespace, base: list[str]) -> int:
    """Print the trials, write the preset and trials table (and the report); the status."""
    from pccl_agent.research.search_report import trials_table

    print("\n".join(trials_table(search)))
    folder = Path(args.root) / search["name"]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "trials.json").write_text(json.dumps(search, indent=2))
    targets = [folder]
    if args.report:
        targets.append(Path(args.report) / SEARCHES / search["name"])
    best = next((t for t in search["trials"] if t["id"] == search["best"]), None)
    preset = None
    if best is not None:
        preset = preset_text(base, best["config"], (
            f"# experiments tune {search['name']}: the best of {len(search['trials'])} "
            f"trials ({METRIC} {best['last']:.2f} after {best['epochs']} epochs).\n"
            "# Train it with: python -m pccl_agent.apps.train --config THIS_FILE\n"))
        if args.preset_out:
            Path(args.preset_out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.preset_out).write_text(preset)
    for target in targets:
        target.mkdir(parents=True, exist_ok=True)
        (target / "trials.json").write_text(json.dumps(search, indent=2))
        if preset is not None:
            (target / "best.yaml").write_text(preset)
    if args.report:
        from pccl_agent.research.report import write_report

        records = Path(args.records) if args.records else None
        print(f"wrote {write_report(Path(args.grids), Path(args.report), records)}")
    if preset is None:
        print("experiments tune: no trial ran its full length: no preset written",
              file=sys.stderr)
        return EXIT_FAILED
    print(f"experiments tune: best trial {best['id']} ({METRIC} {best['last']:.2f}); "
          f"train it with: python -m pccl_agent.apps.train --config {folder / 'best.yaml'}")
    return EXIT_OK
