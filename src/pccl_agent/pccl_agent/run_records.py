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

    python -m pccl_agent.run_records --root runs/experiments --records docs/results/runs

records every complete run folder that has no record yet (``experiments`` does this itself)
and adds the policy to records made before records kept one, where the run folder that
made them is still there. A record is never replaced by a run of the same name: delete it
first to re-record.

    python -m pccl_agent.run_records --verify docs/results/runs/paper/dense-pccl-s0 ...

runs both final evaluations of each record again on its committed policy, with the settings
its evaluation files name, and says whether every success count matches (exit 1 if not).
"""

from __future__ import annotations

import argparse
import contextlib
import gzip
import io
import json
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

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


def write_record(run_dir: Path, record_dir: Path, replace: bool = False) -> None:
    """Record the complete run ``run_dir`` as ``record_dir``.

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
        _copy_policy(run_dir, staging / POLICY)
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


def _copy_policy(run_dir: Path, target: Path) -> bool:
    """Put the run's final policy at ``target``: exported from its training checkpoint, or
    copied where the run has only a policy (itself restored from a record). False if it
    has neither. A checkpoint that cannot be exported raises ValueError with the reason."""
    if (run_dir / CHECKPOINT).exists():
        from pccl_agent.checkpoint import CheckpointError  # torch: only when there is one
        from pccl_agent.policy import export_policy

        try:
            export_policy(run_dir / CHECKPOINT, target)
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
    or the run has no checkpoint or policy. The file is written atomically."""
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
    the ``grid/run`` names recorded and those given a policy. Runs that cannot be recorded
    (no metrics, no config, a broken checkpoint) are said so on stderr and skipped."""
    written, policies = [], []
    for provenance in sorted(root.glob("*/*/provenance.json")):
        run_dir = provenance.parent
        if run_dir.name.startswith("."):  # a staging folder of an interrupted restore
            continue
        name = f"{run_dir.parent.name}/{run_dir.name}"
        if not is_complete(run_dir):
            continue
        try:
            if not (records / name).exists():
                write_record(run_dir, records / name)
                written.append(name)
            elif add_policy(run_dir, records / name):
                policies.append(name)
        except (ValueError, OSError) as exc:
            print(f"run_records: {name} not recorded: {exc}", file=sys.stderr)
    return written, policies


@dataclass
class Verdict:
    """One final evaluation of a record, run again on its committed policy."""

    record: str
    evaluation: str
    matches: bool
    detail: str


def _evaluate_args(record_dir: Path, recorded: dict, out: Path) -> list[str]:
    """``evaluate`` arguments that repeat the evaluation ``recorded`` describes."""
    epsilons = [r["epsilon"] for r in recorded["results"]]
    return ["--checkpoint", str(record_dir), "--episodes", str(recorded["episodes"]),
            "--seed", str(recorded["seed"]), "--epsilon", repr(recorded["epsilon"]),
            "--ladder", ",".join(repr(e) for e in epsilons),
            "--arm-mode", recorded["arm_mode"],
            "--position-noise-std", repr(recorded["position_noise_std"]),
            "--actuation-delay", repr(recorded["actuation_delay_s"]), "--json", str(out)]


def compare_results(recorded: list[dict], again: list[dict], tol: float = 1e-6) -> list[str]:
    """The differences between two evaluations' rung lists: success counts must be equal,
    errors equal within ``tol`` (another CPU's BLAS may round the last bits otherwise)."""
    if [r["epsilon"] for r in recorded] != [r["epsilon"] for r in again]:
        return ["the precisions differ"]
    problems = []
    for old, new in zip(recorded, again, strict=True):
        if old["successes"] != new["successes"]:
            problems.append(f"epsilon {old['epsilon']:g}: {new['successes']} successes, "
                            f"recorded {old['successes']}")
        for key in ("mean_pos_err", "median_pos_err", "mean_orient_err",
                    "median_orient_err"):
            if abs(old[key] - new[key]) > tol:
                problems.append(f"epsilon {old['epsilon']:g}: {key} {new[key]:.6g}, "
                                f"recorded {old[key]:.6g}")
    return problems


def verify_record(record_dir: Path) -> list[Verdict]:
    """Run the record's final evaluations again on its committed policy and compare."""
    from pccl_agent import evaluate

    if not is_record(record_dir):
        raise ValueError(f"{record_dir} is not a whole run record")
    if not (record_dir / POLICY).exists():
        raise ValueError(f"{record_dir} has no {POLICY} (recorded before records kept the "
                         "policy): there is nothing to evaluate again")
    verdicts = []
    with tempfile.TemporaryDirectory() as tmp:
        for which, name in EVAL_FILES.items():
            recorded = json.loads((record_dir / name).read_text())
            out = Path(tmp) / name
            with contextlib.redirect_stdout(io.StringIO()):
                code = evaluate.main(_evaluate_args(record_dir, recorded, out))
            if code != 0:
                verdicts.append(Verdict(str(record_dir), which, False,
                                        f"evaluate exited {code}"))
                continue
            problems = compare_results(recorded["results"],
                                       json.loads(out.read_text())["results"])
            rates = ", ".join(f"{r['epsilon']:g}: {r['success_rate']:.2f}"
                              for r in recorded["results"])
            verdicts.append(Verdict(str(record_dir), which, not problems,
                                    "; ".join(problems) or f"same success ({rates})"))
    return verdicts


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="run_records", description=__doc__,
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
        return 2
    written, policies = record_all(root, Path(args.records))
    for name in written:
        print(f"recorded {name}")
    for name in policies:
        print(f"added the policy to {name}")
    print(f"run_records: {len(written)} new record(s), {len(policies)} policies added, "
          f"under {args.records}")
    return 0


def _verify_main(records: list[Path]) -> int:
    all_match = True
    for record_dir in records:
        try:
            verdicts = verify_record(record_dir)
        except (ValueError, OSError) as exc:
            print(f"run_records: {exc}", file=sys.stderr)
            return 2
        for v in verdicts:
            all_match &= v.matches
            print(f"{'ok  ' if v.matches else 'DIFF'} {v.record} {v.evaluation}: {v.detail}")
    return 0 if all_match else 1


if __name__ == "__main__":
    sys.exit(main())
