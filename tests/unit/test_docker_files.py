"""What can be checked of the Docker image without a Docker engine (none runs here)."""

from __future__ import annotations

import ast
import shlex
from pathlib import Path

import yaml

ROOT = Path(__file__).parents[2]
DOCKER = ROOT / "docker"


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = (DOCKER / "Dockerfile").read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            keyword, _, rest = line.partition(" ")
            out.append((keyword.upper(), rest.strip()))
    return out


def test_dockerfile_is_on_the_official_jazzy_image_and_copies_existing_paths() -> None:
    instructions = dockerfile_instructions()
    assert instructions[0] == ("FROM", "ros:jazzy-ros-base")
    known = {"FROM", "ARG", "RUN", "ENV", "WORKDIR", "COPY", "ENTRYPOINT", "CMD"}
    assert {k for k, _ in instructions} <= known
    copies = [shlex.split(rest) for k, rest in instructions if k == "COPY"]
    assert copies
    for *sources, _dest in copies:
        for source in sources:
            assert (ROOT / source).exists(), f"COPY source {source} missing"


def test_default_command_and_entrypoint_exist() -> None:
    instructions = dict(dockerfile_instructions())
    assert yaml.safe_load(instructions["CMD"])[:4] == ["ros2", "run", "pccl_agent", "train"]
    entry = ROOT / "docker" / "entrypoint.sh"
    assert entry.exists() and entry.stat().st_mode & 0o111
    setup = (ROOT / "src/pccl_agent/setup.py").read_text()
    assert "train = pccl_agent.apps.train:main" in setup


def test_compose_parses_and_points_at_real_files() -> None:
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    assert set(compose["services"]) == {"sim", "real"}
    build = compose["services"]["sim"]["build"]
    assert (DOCKER / build["context"] / build["dockerfile"]).exists()
    real = compose["services"]["real"]["command"]
    assert real[:4] == ["ros2", "launch", "pccl_agent", "serve.launch.py"]
    assert (ROOT / "src/pccl_agent/launch/serve.launch.py").exists()


def test_launch_files_define_a_launch_description_and_are_installed() -> None:
    for path in (ROOT / "src").glob("*/launch/*.launch.py"):
        tree = ast.parse(path.read_text(), str(path))
        names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert "generate_launch_description" in names, path
    for pkg in ("pccl_agent", "pccl_sim_bridge", "pccl_curriculum"):
        setup = (ROOT / "src" / pkg / "setup.py").read_text()
        assert 'glob("launch/*.launch.py")' in setup and 'glob("config/*.yaml")' in setup


def test_launch_files_start_executables_that_exist() -> None:
    scripts = ""
    for pkg in ("pccl_agent", "pccl_sim_bridge", "pccl_curriculum"):
        scripts += (ROOT / "src" / pkg / "setup.py").read_text()
    for path in (ROOT / "src").glob("*/launch/*.launch.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "Node":
                kwargs = {k.arg: k.value for k in node.keywords}
                executable = ast.literal_eval(kwargs["executable"])
                package = ast.literal_eval(kwargs["package"])
                assert f"{executable} = {package}." in scripts, (path.name, executable)
