"""Run records: the few small files of a finished experiment run, kept in git.

A run folder under ``runs/experiments/<grid>/<run>/`` holds a 5 MB checkpoint, TensorBoard
events and logs, and it is not committed, so it lives only as long as the machine that
trained it. The paper's grid takes far longer than one machine lives (10 seeds x 4 runs x
~37 min), so what the report needs from each finished run is committed instead: its
provenance, config, training summary, both final evaluations and its per-epoch metrics
(gzipped), about 150 KB a run, under ``docs/results/runs/<grid>/<run>/``.

``experiments`` writes a record when a run completes and, before it plans a grid, restores
the records of runs missing under its root, so the same command on a fresh clone continues
the grid instead of retraining it. ``report`` reads a record wherever the run folder is
missing.

A record also keeps the run's final policy, ``policy.pt`` (~0.6 MB: the actor and input
normalizer exported from the 5 MB training checkpoint; ``policy.export_policy``). So
``evaluate``, ``render`` and ``serve`` take a record folder as their ``--checkpoint``, and
anyone can check a committed number by evaluating the committed policy again. A restored
run has the policy and no training checkpoint: it can be reported, evaluated, rendered and
served, not resumed.

    python -m pccl_agent.research.run_records --root runs/experiments --records docs/results/runs

records every complete run folder that has no record yet (``experiments`` does this itself)
and adds the policy to records made before records kept one, where the run folder that
made them is still there. A record is never replaced by a run of the same name: delete it
first to re-record.

    python -m pccl_agent.research.run_records --verify docs/results/runs/paper/dense-pccl-s0 ...

runs both final evaluations of each record again on its committed policy, with the settings
its evaluation files name, and says whether they come out the same. On a machine that
rounds like the one that made the record (``machine.rounds_like_this_machine``: the same
CPU model, family and vector ISA and library versions, all recorded) that means the same epoch, the
same success count at every precision and final errors within 0.1 mm / 0.1 mrad
(``ERROR_TOLERANCE``). Elsewhere float32 rounding differs, and a closed loop amplifies it:
an episode near the success boundary, and any episode on the noisy stand-in arm, can take
another path and end on the other side of it. The re-run is then, goal by goal, a fresh
draw of the same policy, and only a statistical check is possible: each rung's success
count must lie within ``cross_machine_allowance`` (three SDs of the difference of two
independent draws at the recorded rate) and errors are not compared (measured between two
AMD EPYC machines of different ISAs: the precise-v2 sparse records up to 6 of 100 stand-in
goals apart, a no-curriculum sparse record 7 apart at a rate of 0.67, one median
orientation error 0.198 against 0.178 rad where most episodes failed). The verdict says
which comparison was made. Exit 1 if one differs, 2 if a record cannot be verified.
"""

from __future__ import annotations

import argparse
import contextlib
import gzip
import io
import json
import math
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from pccl_agent.training.machine import rounds_like_this_machine
from pccl_msgs_py.exit_codes import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    sigterm_as_interrupt,
)

DEFAULT_RECORDS = Path("docs/results/runs")
"""Where records live in the repository."""
EVAL_FILES = {"kinematic": "eval_kinematic.json", "standin": "eval_real_standin.json"}
"""The two final evaluations every complete run has."""
RECORD_FILES = ("provenance.json", "config.yaml", "summary.json", *EVAL_FILES.values())
"""Copied as they are; ``metrics.csv`` is stored as ``metrics.csv.gz``."""
METRICS, METRICS_GZ = "metrics.csv", "metrics.csv.gz"
CHECKPOINT, POLICY = "checkpoint.pt", "policy.pt"
"""The run's training checkpoint, and the acting half of it that a record keeps."""


def eval_paths(run_dir: Path) -> dict[str, Path]:
    """The final evaluation files of a run, by arm mode."""
    return {which: run_dir / name for which, name in EVAL_FILES.items()}


def is_complete(run_dir: Path) -> bool:
    """Trained (training summary written) and evaluated in both arm modes."""
    return (run_dir / "summary.json").exists() and all(p.exists()
                                                       for p in eval_paths(run_dir).values())


def is_record(record_dir: Path) -> bool:
    """Whether ``record_dir`` holds a whole record (written atomically, so no half ones)."""
    return all((record_dir / name).exists() for name in (*RECORD_FILES, METRICS_GZ))


def read_metrics_text(run_or_record: Path) -> str | None:
    """The per-epoch metrics CSV of a run folder or a record, byte for byte (the csv
    module's CRLF line ends kept), or None if it has none."""
    if (run_or_record / METRICS).exists():
        return (run_or_record / METRICS).read_bytes().decode()
    if (run_or_record / METRICS_GZ).exists():
        return gzip.decompress((run_or_record / METRICS_GZ).read_bytes()).decode()
    return None


def write_record(run_dir: Path, record_dir: Path, replace: bool = False) -> str | None:
    """Record the complete run ``run_dir`` as ``record_dir``; return why the record has no
    policy (the run has no usable checkpoint of the evaluated epoch), or None.

    The measured numbers are recorded whatever becomes of the policy: a checkpoint that
    cannot be exported leaves a record without ``policy.pt``, and the reason is returned.

    An existing record is never replaced unless ``replace`` says so (``FileExistsError``):
    a committed record is measured data, and a run of another training that happens to
    share its name (another --eval-episodes, another code's defaults) must not erase it.
    Written to a sibling temporary folder and renamed into place (the old record moved
    aside first and deleted last), so an interrupted call leaves a whole record, old or new.
    """
    if not is_complete(run_dir) or not (run_dir / "provenance.json").exists() or \
            not (run_dir / "config.yaml").exists() or not (run_dir / METRICS).exists():
        raise ValueError(f"{run_dir} is not a complete experiment run (it needs its "
                         f"provenance, config, metrics, summary and both evaluations)")
    if record_dir.exists() and not replace:
        raise FileExistsError(f"{record_dir} exists; a record is not replaced unless asked")
    record_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{record_dir.name}-", dir=record_dir.parent))
    staging.chmod(0o755)  # mkdtemp's 0700 would make a record private to its writer
    retired = None
    try:
        for name in RECORD_FILES:
            shutil.copy2(run_dir / name, staging / name)
        # mtime=0: the same metrics give the same bytes, so an unchanged record is no diff.
        (staging / METRICS_GZ).write_bytes(
            gzip.compress((run_dir / METRICS).read_bytes(), compresslevel=9, mtime=0))
        try:
            no_policy = None if _copy_policy(run_dir, staging / POLICY) else \
                f"{run_dir} has no {CHECKPOINT} or {POLICY}"
        except ValueError as exc:
            no_policy = str(exc)
            for leftover in (staging / POLICY, staging / f"{POLICY}.tmp"):
                leftover.unlink(missing_ok=True)
        if record_dir.exists():
            retired = Path(tempfile.mkdtemp(prefix=f".{record_dir.name}-old-",
                                            dir=record_dir.parent))
            record_dir.rename(retired / record_dir.name)
        staging.rename(record_dir)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
        if retired is not None:
            if not record_dir.exists():  # the new one never arrived: put the old one back
                (retired / record_dir.name).rename(record_dir)
            shutil.rmtree(retired)
    return None if no_policy is None else f"recorded without its policy: {no_policy}"


def _evaluated_progress(run_dir: Path) -> dict[str, int]:
    """The epoch and env steps of the policy the run's final evaluations measured (both
    evaluations name the epoch, the training summary the env steps); ValueError if the
    files disagree or lack them."""
    try:
        epochs = {json.loads(p.read_text())["epoch"] for p in eval_paths(run_dir).values()}
        env_steps = json.loads((run_dir / "summary.json").read_text())["env_steps"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"its evaluations or summary cannot be read ({exc})") from exc
    if len(epochs) != 1:
        raise ValueError(f"its two evaluations are of different epochs {sorted(epochs)}")
    return {"epoch": epochs.pop(), "env_steps": env_steps}


def _copy_policy(run_dir: Path, target: Path) -> bool:
    """Put the run's final policy at ``target``: exported from its training checkpoint, or
    copied where the run has only a policy (itself restored from a record). False if it
    has neither. ValueError says why a checkpoint cannot be exported: unloadable, or not
    at the epoch and env steps its evaluations measured (a run resumed for more epochs
    since). Written atomically either way."""
    if (run_dir / CHECKPOINT).exists():
        from pccl_agent.training.checkpoint import CheckpointError  # torch: only when there is one
        from pccl_agent.training.policy import export_policy

        try:
            export_policy(run_dir / CHECKPOINT, target, _evaluated_progress(run_dir))
        except CheckpointError as exc:
            raise ValueError(f"its policy cannot be exported: {exc}") from exc
        return True
    if (run_dir / POLICY).exists():
        partial = target.with_name(target.name + ".tmp")
        shutil.copy2(run_dir / POLICY, partial)
        partial.replace(target)  # a record never holds half a policy
        return True
    return False


def same_run(run_dir: Path, record_dir: Path) -> bool:
    """Whether ``record_dir`` was made from ``run_dir``: the same training summary and the
    same final evaluations, byte for byte."""
    names = ("summary.json", *EVAL_FILES.values())
    return all((run_dir / n).is_file() and (record_dir / n).is_file()
               and (run_dir / n).read_bytes() == (record_dir / n).read_bytes() for n in names)


def add_policy(run_dir: Path, record_dir: Path) -> bool:
    """Give ``record_dir`` (a record without a policy) the policy of ``run_dir``, the run it
    was made from; False (nothing written) if the record has one, the run is another one
    or the run has no checkpoint or policy; ValueError as ``_copy_policy``."""
    if (record_dir / POLICY).exists() or not is_record(record_dir) or \
            not same_run(run_dir, record_dir):
        return False
    return _copy_policy(run_dir, record_dir / POLICY)


def restore_record(record_dir: Path, run_dir: Path) -> None:
    """Make ``run_dir`` (which must not exist) a complete, reportable run from its record.
    Its provenance says it was restored, so nobody mistakes it for a resumable run."""
    if not is_record(record_dir):
        raise ValueError(f"{record_dir} is not a whole run record")
    if run_dir.exists():
        raise FileExistsError(f"{run_dir} exists; a record never overwrites a run folder")
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{run_dir.name}-", dir=run_dir.parent))
    staging.chmod(0o755)
    try:
        for name in RECORD_FILES:
            shutil.copy2(record_dir / name, staging / name)
        if (record_dir / POLICY).exists():
            shutil.copy2(record_dir / POLICY, staging / POLICY)
        (staging / METRICS).write_bytes((read_metrics_text(record_dir) or "").encode())
        provenance = json.loads((staging / "provenance.json").read_text())
        provenance["restored_from_record"] = str(record_dir)
        (staging / "provenance.json").write_text(json.dumps(provenance, indent=2))
        staging.rename(run_dir)
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def record_all(root: Path, records: Path) -> tuple[list[str], list[str]]:
    """Record every complete run under ``root/<grid>/<run>/`` that has no record yet, and
    give records without a policy the policy of the run folder they were made from; return
    the ``grid/run`` names recorded and those given a policy. Each run folder is held with
    its training lock meanwhile, and one a ``train`` process holds (a run resumed for more
    epochs) is skipped. What cannot be done is said on stderr and skipped."""
    from pccl_agent.training.run_lock import RunFolderBusyError, RunFolderLock

    written, policies = [], []
    for provenance in sorted(root.glob("*/*/provenance.json")):
        run_dir = provenance.parent
        if run_dir.name.startswith("."):  # a staging folder of an interrupted restore
            continue
        name = f"{run_dir.parent.name}/{run_dir.name}"
        record = records / name
        if not is_complete(run_dir) or (record / POLICY).exists():
            continue
        try:
            with RunFolderLock(run_dir):
                if not record.exists():
                    note = write_record(run_dir, record)
                    written.append(name)
                    if note:
                        print(f"run_records: {name} {note}", file=sys.stderr)
                elif add_policy(run_dir, record):
                    policies.append(name)
        except RunFolderBusyError as exc:
            print(f"run_records: {name} skipped: {exc}", file=sys.stderr)
        except (ValueError, OSError) as exc:
            what = "not recorded" if not record.exists() else "has no policy added"
            print(f"run_records: {name} {what}: {exc}", file=sys.stderr)
    return written, policies


@dataclass
class Verdict:
    """One final evaluation of a record, run again on its committed policy."""

    record: str
    evaluation: str
    matches: bool
    detail: str


def _evaluate_args(record_dir: Path, recorded: dict, out: Path) -> list[str]:
    """``evaluate`` arguments that repeat the evaluation ``recorded`` describes, on the
    record's policy file itself (never a training checkpoint that may lie beside it)."""
    epsilons = [r["epsilon"] for r in recorded["results"]]
    return ["--checkpoint", str(record_dir / POLICY), "--episodes", str(recorded["episodes"]),
            "--seed", str(recorded["seed"]), "--epsilon", repr(recorded["epsilon"]),
            "--ladder", ",".join(repr(e) for e in epsilons),
            "--arm-mode", recorded["arm_mode"],
            "--position-noise-std", repr(recorded["position_noise_std"]),
            "--actuation-delay", repr(recorded["actuation_delay_s"]), "--json", str(out)]


ERROR_KEYS = ("mean_pos_err", "median_pos_err", "mean_orient_err", "median_orient_err")
ERROR_TOLERANCE = 1e-4
"""How far (m or rad) a re-run's final errors may drift and still be the same policy:
far above the rounding another CPU's float kernels can add over a closed-loop episode, far
below what any other policy changes."""


CROSS_MACHINE_SIGMAS = 3.0
"""How many SDs of the difference of two independent evaluations a re-run on a machine that
rounds differently may be off by."""


def cross_machine_allowance(successes: int, episodes: int) -> int:
    """How many successes a re-run on another machine may differ by: each goal's outcome a
    fresh Bernoulli draw at the recorded rate p, so the difference of two counts has SD
    sqrt(2 n p (1 - p)); three of those, rounded up, and at least one goal.

    >>> cross_machine_allowance(99, 100), cross_machine_allowance(67, 100)
    (5, 20)
    """
    p = successes / episodes
    return max(1, math.ceil(CROSS_MACHINE_SIGMAS * math.sqrt(2 * episodes * p * (1 - p))))


def compare_results(recorded: list[dict], again: list[dict], tol: float = ERROR_TOLERANCE,
                    same_machine: bool = True) -> tuple[list[str], float]:
    """The differences between two evaluations' rung lists, and the largest error drift
    seen: on the same machine success counts must be equal and errors within ``tol``; on
    another, counts within ``cross_machine_allowance`` and errors not compared."""
    if [r["epsilon"] for r in recorded] != [r["epsilon"] for r in again]:
        return ["the precisions differ"], math.inf
    problems, drift = [], 0.0
    for old, new in zip(recorded, again, strict=True):
        allowed = 0 if same_machine else cross_machine_allowance(old["successes"],
                                                                 old["episodes"])
        if abs(old["successes"] - new["successes"]) > allowed:
            problems.append(f"epsilon {old['epsilon']:g}: {new['successes']} successes, "
                            f"recorded {old['successes']}"
                            + ("" if same_machine else f" (more than {allowed} apart)"))
        if not same_machine:
            drift = max([drift, *(abs(old[key] - new[key]) for key in ERROR_KEYS)])
            continue
        for key in ERROR_KEYS:
            drift = max(drift, abs(old[key] - new[key]))
            if abs(old[key] - new[key]) > tol:
                problems.append(f"epsilon {old['epsilon']:g}: {key} {new[key]:.6g}, "
                                f"recorded {old[key]:.6g}")
    return problems, drift


def verify_record(record_dir: Path) -> list[Verdict]:
    """Run the record's final evaluations again on its committed policy and compare: the
    same epoch, the same success count at every precision, final errors within
    ``ERROR_TOLERANCE``. ValueError if the record cannot be verified at all."""
    from pccl_agent.apps import evaluate

    if not is_record(record_dir):
        raise ValueError(f"{record_dir} is not a whole run record")
    if not (record_dir / POLICY).exists():
        raise ValueError(f"{record_dir} has no {POLICY} (recorded before records kept the "
                         "policy): there is nothing to evaluate again")
    verdicts = []
    provenance = record_dir / "provenance.json"
    facts = json.loads(provenance.read_text()).get("machine") if provenance.exists() else None
    same_machine = rounds_like_this_machine(facts)
    how = ("same success" if same_machine else "made on another (or an unrecorded) machine: "
           "success within the binomial allowance")
    with tempfile.TemporaryDirectory() as tmp:
        for which, name in EVAL_FILES.items():
            try:
                recorded = json.loads((record_dir / name).read_text())
                args = _evaluate_args(record_dir, recorded, Path(tmp) / name)
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{record_dir / name} is not an evaluation file this "
                                 f"version can repeat ({type(exc).__name__}: {exc})") from exc
            with contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()) as errors:
                code = evaluate.main(args)
            if code == EXIT_INTERRUPTED:  # Ctrl-C or SIGTERM stops the whole verify
                raise KeyboardInterrupt(f"interrupted while evaluating {record_dir / name}")
            if code != 0:
                verdicts.append(Verdict(str(record_dir), which, False,
                                        f"evaluate exited {code}: "
                                        f"{errors.getvalue().strip()}"))
                continue
            again = json.loads((Path(tmp) / name).read_text())
            problems, drift = compare_results(recorded["results"], again["results"],
                                              same_machine=same_machine)
            if again["epoch"] != recorded["epoch"]:
                problems.insert(0, f"the policy is of epoch {again['epoch']}, the "
                                   f"evaluation of epoch {recorded['epoch']}")
            rates = ", ".join(f"{r['epsilon']:g}: {r['success_rate']:.2f}"
                              for r in recorded["results"])
            verdicts.append(Verdict(
                str(record_dir), which, not problems, "; ".join(problems)
                or f"{how} ({rates}); errors within {drift:.1e}"))
    return verdicts


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="run_records", description=__doc__, allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--root", default="runs/experiments", help="the experiments' run folders")
    p.add_argument("--records", default=str(DEFAULT_RECORDS), help="where records go")
    p.add_argument("--verify", nargs="+", metavar="RECORD",
                   help="instead: evaluate these records' policies again and compare with "
                        "their evaluation files (exit 1 on any difference)")
    args = p.parse_args(argv)
    if args.verify:
        return _verify_main([Path(r) for r in args.verify])
    root = Path(args.root)
    if not root.is_dir():
        print(f"run_records: no run folder '{root}'", file=sys.stderr)
        return EXIT_USAGE
    written, policies = record_all(root, Path(args.records))
    for name in written:
        print(f"recorded {name}")
    for name in policies:
        print(f"added the policy to {name}")
    print(f"run_records: {len(written)} new record(s), {len(policies)} policies added, "
          f"under {args.records}")
    return EXIT_OK


def _verify_main(records: list[Path]) -> int:
    """0 if every record's evaluations came out the same, 1 if one differs, 2 if one could
    not be verified at all (every record is tried either way)."""
    differs = unverifiable = False
    with sigterm_as_interrupt():
        for record_dir in records:
            try:
                verdicts = verify_record(record_dir)
            except (ValueError, OSError) as exc:
                print(f"run_records: cannot verify: {exc}", file=sys.stderr)
                unverifiable = True
                continue
            except KeyboardInterrupt:
                print(f"run_records: interrupted at {record_dir}; the records before it are "
                      "verified above", file=sys.stderr)
                return EXIT_INTERRUPTED
            for v in verdicts:
                differs |= not v.matches
                print(f"{'ok  ' if v.matches else 'DIFF'} {v.record} {v.evaluation}: "
                      f"{v.detail}", flush=True)
    return EXIT_USAGE if unverifiable else EXIT_FAILED if differs else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
