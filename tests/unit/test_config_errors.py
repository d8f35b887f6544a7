"""Malformed config files: each is refused with one line naming the file, the key path, what
was expected and what was found (did-you-mean for an unknown name), never another exception."""

from __future__ import annotations

from pathlib import Path

import pytest

from pccl_agent.config import (
    ConfigError,
    ExperimentConfig,
    apply_overrides,
    load_yaml,
    paper_defaults_for,
    preset_overrides,
)

MALFORMED = {
    # name: (file text, what the one line must contain besides the file's path)
    "top-level list": ("- train\n- task\n", ["expected a mapping of config sections",
                                             "found a list"]),
    "top-level string": ("just some words\n", ["expected a mapping of config sections",
                                               "found the string 'just some words'"]),
    "section not a mapping": ("task: 5\n", ["task: expected a mapping of task fields",
                                            "found the number 5"]),
    "section a list": ("train: [1, 2]\n", ["train: expected a mapping", "found a list"]),
    "unknown field": ("train:\n  epoch: 3\n", ["train.epoch: unknown field",
                                               "did you mean 'train.epochs'?"]),
    "unknown section": ("trian:\n  epochs: 3\n", ["trian: unknown config section",
                                                  "did you mean 'train'?"]),
    "nothing close": ("train:\n  zzzzqqq: 1\n", ["train.zzzzqqq: unknown field", "known: ",
                                                 "epochs"]),
    "wrong type": ("train:\n  epochs: many\n", ["train.epochs must be an integer",
                                                "'many'"]),
    "wrong item type": ("ddpg:\n  hidden: [64, x]\n", ["ddpg.hidden must be an integer"]),
    "out of range": ("train:\n  epochs: 0\n", ["train: epochs must be >= 1, got 0"]),
    "out of range, curriculum": ("curriculum:\n  em: -1\n", ["curriculum: em", "> 0",
                                                             "-1"]),
    "not YAML": ("train: [epochs: 3\n", ["not valid YAML at line 2, column 1"]),
    "retired option": ("task:\n  action_power: 3.0\n", ["task.action_power was removed"]),
}


def _refusal(path: Path) -> str:
    """The ConfigError text of loading ``path`` as train and evaluate do."""
    with pytest.raises(ConfigError) as info:
        apply_overrides(ExperimentConfig(), load_yaml(path)).validate()
    return str(info.value)


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_file_is_one_line_naming_file_key_expected_and_found(
        case: str, tmp_path: Path) -> None:
    text, expected = MALFORMED[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    message = _refusal(path)
    assert "\n" not in message, message
    assert message.startswith(f"{path}: "), message
    for part in expected:
        assert part in message, (part, message)


def test_a_value_set_after_the_file_is_not_blamed_on_it(tmp_path: Path) -> None:
    path = tmp_path / "ok.yaml"
    path.write_text("train:\n  epochs: 5\n")
    config = apply_overrides(ExperimentConfig(), load_yaml(path))
    config.validate()
    apply_overrides(config, {"train": {"epochs": 0}})  # a flag, after the file
    with pytest.raises(ConfigError) as info:
        config.validate()
    assert str(info.value) == "train: epochs must be >= 1, got 0"
    config.train.epochs = 7  # as `train --resume RUN --epochs 7` sets it
    config.validate()


def test_empty_files_and_sections_read_as_empty(tmp_path: Path) -> None:
    for text in ("", "task:\n", "# only a comment\n"):
        path = tmp_path / "empty.yaml"
        path.write_text(text)
        apply_overrides(ExperimentConfig(), load_yaml(path)).validate()


def test_an_unreadable_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nowhere\.yaml: cannot read the config file: No such"):
        load_yaml(tmp_path / "nowhere.yaml")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match=r"binary\.yaml: cannot read the config file"):
        load_yaml(binary)


@pytest.mark.parametrize("reward", [[1], {"a": 1}, 5, None])
def test_a_reward_of_the_wrong_type_gets_no_defaults_rather_than_a_type_error(reward) -> None:
    # train reads the reward from the file before the file is checked
    assert paper_defaults_for(reward) == {}
    assert "ddpg" not in preset_overrides("precise", reward)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("position_noise_std", -0.001, "position_noise_std must be >= 0"),
    ("position_noise_std", float("nan"), "position_noise_std must be >= 0"),
    ("actuation_delay_s", 1.5, "actuation_delay_s must be in"),
    ("actuation_delay_s", float("inf"), "actuation_delay_s must be in"),
])
def test_simulated_arm_imperfections_are_checked(field: str, value: float, message: str) -> None:
    config = ExperimentConfig()
    setattr(config.train, field, value)
    with pytest.raises(ValueError, match=message):
        config.validate()


def test_an_attached_arm_refuses_simulated_imperfections() -> None:
    config = ExperimentConfig()
    config.train.spawn_nodes = False
    config.train.position_noise_std = 0.002
    with pytest.raises(ValueError, match="attached arm"):
        config.validate()
