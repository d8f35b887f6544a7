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
missing. A restored run has no checkpoint: it can be reported, not rendered or resumed.

    python -m pccl_agent.run_records --root runs/experiments --records docs/results/runs

records every complete run folder that has no record yet (``experiments`` does this itself).
A record is never replaced by a run of the same name: delete it first to re-record.
"""

from __future__ import annotations

import argparse
import gzip
import json
import shutil
import sys
import tempfile
from pathlib import Path

DEFAULT_RECORDS = Path("docs/results/runs")
"""Where records live in the repository."""
EVAL_FILES = {"kinematic": "eval_kinematic.json", "standin": "eval_real_standin.json"}
"""The two final evaluations every complete run has."""
RECORD_FILES = ("provenance.json", "config.yaml", "summary.json", *EVAL_FILES.values())
"""Copied as they are; ``metrics.csv`` is stored as ``metrics.csv.gz``."""
METRICS, METRICS_GZ = "metrics.csv", "metrics.csv.gz"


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
        (staging / METRICS).write_bytes((read_metrics_text(record_dir) or "").encode())
        provenance = json.loads((staging / "provenance.json").read_text())
        provenance["restored_from_record"] = str(record_dir)
        (staging / "provenance.json").write_text(json.dumps(provenance, indent=2))
        staging.rename(run_dir)
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def record_all(root: Path, records: Path) -> list[str]:
    """Record every complete run under ``root/<grid>/<run>/`` that has no record yet; return
    the ``grid/run`` names recorded. Runs that cannot be recorded (no metrics, no config)
    are said so on stderr and skipped."""
    written = []
    for provenance in sorted(root.glob("*/*/provenance.json")):
        run_dir = provenance.parent
        if run_dir.name.startswith("."):  # a staging folder of an interrupted restore
            continue
        name = f"{run_dir.parent.name}/{run_dir.name}"
        if is_complete(run_dir) and not (records / name).exists():
            try:
                write_record(run_dir, records / name)
            except (ValueError, OSError) as exc:
                print(f"run_records: {name} not recorded: {exc}", file=sys.stderr)
                continue
            written.append(name)
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="run_records", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--root", default="runs/experiments", help="the experiments' run folders")
    p.add_argument("--records", default=str(DEFAULT_RECORDS), help="where records go")
    args = p.parse_args(argv)
    root = Path(args.root)
    if not root.is_dir():
        print(f"run_records: no run folder '{root}'", file=sys.stderr)
        return 2
    written = record_all(root, Path(args.records))
    for name in written:
        print(f"recorded {name}")
    print(f"run_records: {len(written)} new record(s) under {args.records}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
