"""A run's resume history: every ``train --resume`` is kept in the checkpoint and the
training summary (epoch, whether the replay came back, the code that continued the run), so
the report can tell an unbroken run from one that went on from an empty replay buffer."""

from __future__ import annotations

from pathlib import Path

from pccl_agent.research.report import describe_resumes, headline, runs_table
from pccl_agent.training.checkpoint import load_checkpoint
from pccl_agent.training.machine import source_commit


def test_an_unbroken_run_has_an_empty_history(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path)
    result = trainer.run()
    assert result["resumes"] == []
    assert load_checkpoint(tmp_path / "checkpoint.pt")["resumes"] == []


def test_each_resume_is_added_with_its_replay_and_origin(tmp_path: Path,
                                                         small_trainer) -> None:
    first = small_trainer(tmp_path, epochs=1, persist_replay=True)
    first.run()
    second = small_trainer(tmp_path, epochs=2, persist_replay=True)
    second.restore(origin={"commit": "c0ffee", "dirty": False})
    assert second.resumes == [{"epoch": 1, "env_steps": first.env_steps,
                               "replay_restored": True,
                               "transitions_restored": first.env_steps,
                               "commit": "c0ffee", "dirty": False}]
    second.run()
    # resumed again without the replay (not persisted by this config): the buffer starts
    # empty, and the history says so after the earlier entry
    third = small_trainer(tmp_path, epochs=3, persist_replay=False)
    third.restore()
    assert third.resumes[0] == second.resumes[0]
    assert third.resumes[1] == {"epoch": 2, "env_steps": second.env_steps,
                                "replay_restored": False, "transitions_restored": 0}
    assert len(third.buffer) == 0
    result = third.run()
    assert [r["epoch"] for r in result["resumes"]] == [1, 2]
    assert load_checkpoint(tmp_path / "checkpoint.pt")["resumes"] == result["resumes"]


def test_a_replay_file_is_not_restored_when_the_config_does_not_persist_it(
        tmp_path: Path, small_trainer) -> None:
    small_trainer(tmp_path, epochs=1, persist_replay=True).run()
    assert list((tmp_path / "replay").glob("*.pt"))
    resumed = small_trainer(tmp_path, epochs=2, persist_replay=False)
    resumed.restore()
    assert resumed.resumes[-1]["replay_restored"] is False and len(resumed.buffer) == 0


def test_the_commit_is_this_checkout_s() -> None:
    origin = source_commit()
    assert set(origin) == {"commit", "dirty"}
    assert len(origin["commit"]) == 40 or origin["commit"] == "unknown"


def test_the_report_marks_empty_replay_resumes_and_unrecorded_histories() -> None:
    assert describe_resumes(None) == "*not recorded*"
    assert describe_resumes([]) == "unbroken"
    text = describe_resumes([
        {"epoch": 135, "replay_restored": True, "commit": "78a0607" + "0" * 33},
        {"epoch": 900, "replay_restored": False}])
    assert text == "at epoch 135, replay restored, 78a0607000; at epoch 900, **empty replay**"
    reconstructed = [{"epoch": None, "replay_restored": False,
                      "reconstructed_from": "stopped at epoch ~420, docs/benchmarks.md"}]
    assert describe_resumes(reconstructed) == (
        "**empty replay** (stopped at epoch ~420, docs/benchmarks.md)")
    run = {"folder": "sparse-pccl-s5", "seed": 5, "epochs": 3000, "commit": "a" * 40,
           "machine": "AMD EPYC", "reused_from": None,
           "resumes": [{"epoch": 37, "replay_restored": False}]}
    rows = [line for line in runs_table({"sparse/pccl": {"runs": [run]}})
            if line.startswith("| sparse/pccl")]
    assert rows == ["| sparse/pccl | sparse-pccl-s5 | 5 | 3000 | aaaaaaaaaa | AMD EPYC | "
                    "at epoch 37, **empty replay** |"]


def test_the_headline_names_runs_resumed_from_an_empty_replay() -> None:
    def cell(runs: list[tuple[str, list | None]]) -> dict:
        return {"seeds": list(range(len(runs))), "e_m": 0.02,
                "final_eval_success": {"mean": 0.5, "std": 0.1,
                                       "per_seed": [0.4, 0.6][:len(runs)]},
                "env_steps": {"mean": 1000.0, "std": 0.0},
                "runs": [{"folder": f, "resumes": r} for f, r in runs]}

    restored = [{"epoch": 100, "replay_restored": True}]
    empty = [{"epoch": None, "replay_restored": False}]
    clean = headline("g", {"sparse/pccl": cell([("sparse-pccl-s0", restored)]),
                           "sparse/ddpg": cell([("sparse-ddpg-s0", None)])})
    assert len(clean) == 1 and "empty replay" not in clean[0]
    flagged = headline("g", {"sparse/pccl": cell([("sparse-pccl-s0", []),
                                                  ("sparse-pccl-s3", empty)]),
                             "sparse/ddpg": cell([("sparse-ddpg-s3", restored + empty)])})
    assert flagged[0].endswith("its seed: sparse-pccl-s3, sparse-ddpg-s3 (runs table).")
