"""TrainingSession on the in-process arm: what it builds, what it tells a person before and
during a run (banner, ETA, one line per evaluation with the precision ladder), resuming,
and the small pure helpers (the simulator config both transports run, ETA formatting)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pccl_agent.config import ExperimentConfig, TrainConfig
from pccl_agent.training.session import LADDER, TrainingSession, _duration, sim_config_for
from pccl_agent.training.trainer import seeds_for


def tiny_config(run_dir: Path, **train) -> ExperimentConfig:
    cfg = ExperimentConfig()
    fields = {"epochs": 2, "eval_every": 2, "eval_goals": 2, "episodes_per_epoch": 2,
              "buffer_size": 2000, "transport": "inproc", "run_dir": str(run_dir),
              "progress": False, "tensorboard": False, **train}
    cfg.train = TrainConfig(**fields)
    cfg.ddpg.updates_per_epoch = 2
    cfg.ddpg.hidden = (16, 16)
    cfg.task.max_steps = 10
    return cfg.validate()


def test_the_ladder_is_evaluates_default() -> None:
    from pccl_agent.apps.evaluate import DEFAULT_LADDER

    assert tuple(LADDER) == tuple(DEFAULT_LADDER)


def test_both_transports_simulate_the_same_arm_for_a_config() -> None:
    cfg = ExperimentConfig()
    cfg.train.arm_mode, cfg.train.seed = "dynamic", 4
    sim = sim_config_for(cfg)
    assert (sim.mode, sim.seed) == ("dynamic", seeds_for(4)["sim"])
    assert sim_config_for(cfg).seed == sim.seed  # deterministic
    cfg.train.seed = 5
    assert sim_config_for(cfg).seed != sim.seed


@pytest.mark.parametrize(("seconds", "text"), [
    (-5.0, "0 s"), (0.0, "0 s"), (40.4, "40 s"), (59.4, "59 s"), (60.0, "1 min"),
    (754.0, "13 min"), (3600.0, "1 h 00 min"), (3661.0, "1 h 01 min"),
    (90061.0, "25 h 01 min")])
def test_an_eta_reads_at_a_glance(seconds: float, text: str) -> None:
    assert _duration(seconds) == text


def test_a_run_says_where_it_writes_what_it_trains_and_how_it_goes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tiny_config(tmp_path / "run")
    with TrainingSession(cfg, tmp_path / "run", recipe="paper") as session:
        assert (tmp_path / "run" / "checkpoint.pt").exists()  # resumable before any epoch
        assert session.trainer.epoch == 0 and not session.ladder_evaluations
        result = session.run()
    assert result["epochs"] == 2 and result["run_dir"] == str(tmp_path / "run")
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"train: run folder {tmp_path / 'run'}"
    assert err[1].startswith(f"train: recipe paper; reward dense, curriculum "
                             f"{cfg.curriculum.kind} to e_m {cfg.final_precision:g} m / rad")
    assert "transport inproc, arm kinematic, seed 0" in err[1]
    assert err[2].startswith("train: epochs 0..2 of 2 (2 episodes and 2 updates each)")
    assert re.fullmatch(r"train: replay saved with each checkpoint in .*replay: \d+ B a "
                        r"transition, at most [\d.,]+ MB for this run \(40 transitions\)",
                        err[3]), err[3]
    assert re.fullmatch(r"train: epoch 1 took [\d.]+ s: ETA \d+ s for the 1 left .*", err[4])
    (evaluation,) = [line for line in err if line.startswith("train: epoch 2/2")]
    assert "ladder: at the end (evaluate)" in evaluation and "(measured)" in evaluation
    assert not any("tensorboard" in line for line in err)


def test_a_watched_inproc_run_evaluates_the_ladder(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tiny_config(tmp_path / "run", progress=True, epochs=1, eval_every=1,
                      persist_replay=False)
    with TrainingSession(cfg, tmp_path / "run") as session:
        assert session.ladder_evaluations
        assert "replay NOT saved" in session.banner()[3]
        assert "recipe (not named)" in session.banner()[1]
        session.run()
    (evaluation,) = [line for line in capsys.readouterr().err.splitlines()
                     if line.startswith("train: epoch 1/1")]
    rungs = re.search(r"ladder (.*?);", evaluation).group(1)
    assert re.findall(r"([\d.]+): \d\.\d\d", rungs) == [f"{e:g}" for e in LADDER]


def test_a_resumed_session_continues_from_the_checkpoint(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    run = tmp_path / "run"
    with TrainingSession(tiny_config(run, epochs=1, eval_every=1), run) as session:
        session.run()
    cfg = tiny_config(run, epochs=2, eval_every=1)
    with TrainingSession(cfg, run, resume=True) as session:
        assert session.trainer.epoch == 1
        assert session.banner()[2].startswith("train: epochs 1..2 of 2")
        assert session.trainer.resumes[-1]["replay_restored"]
        assert session.run()["epochs"] == 2
    err = capsys.readouterr().err
    assert "train: epoch 2/2" in err


def test_tensorboard_is_announced_and_written(tmp_path: Path) -> None:
    pytest.importorskip("torch.utils.tensorboard")
    cfg = tiny_config(tmp_path / "run", tensorboard=True, epochs=1, eval_every=1)
    with TrainingSession(cfg, tmp_path / "run") as session:
        assert session.banner()[-1] == f"train: watch it with: tensorboard --logdir " \
                                       f"{tmp_path / 'run' / 'tb'}"
        session.run()
    assert list((tmp_path / "run" / "tb").glob("events.out.tfevents.*"))
