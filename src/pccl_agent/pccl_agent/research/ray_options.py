"""The command-line options that place runs on Ray, checked without importing Ray.

``experiments --backend ray`` and ``experiments tune`` share them; Ray itself loads only once
the arguments are known to be good (``ray_backend.connect``), so a typo costs no start-up.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml


def parse_address(address: str) -> str:
    """``address`` checked: 'HOST:PORT' (a cluster's head, as ``ray start --head`` prints
    it), 'ray://HOST:PORT' (Ray Client) or 'auto'; ValueError with a one-line reason."""
    if address == "auto":
        return address
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--address must be HOST:PORT (the head's address that `ray start "
                         f"--head --port PORT` prints), got '{address}'")
    return address


def add_ray_arguments(p: argparse.ArgumentParser, backend: bool = True) -> None:
    """The options that place runs on Ray, shared by the grid and ``tune``."""
    ray = p.add_argument_group("Ray (docs/cluster.md)")
    if backend:
        ray.add_argument("--backend", choices=("local", "ray"), default="local",
                         help="local: processes on this machine; ray: every run a Ray task "
                              "(default %(default)s)")
    ray.add_argument("--address", metavar="HOST:PORT", default=None,
                     help="the Ray cluster's head (what `ray start --head` prints); without "
                          "it a local Ray is started with --jobs CPUs")
    ray.add_argument("--cpus-per-run", type=float, default=1.0, metavar="N",
                     help="CPUs each Ray task reserves (default %(default)s)")
    ray.add_argument("--runtime-env", metavar="FILE.yaml", default=None,
                     help="a Ray runtime environment for the workers (pip packages, "
                          "env_vars, working_dir), when they lack the project's venv")
    if backend:
        ray.add_argument("--shared-root", metavar="PATH", default=None,
                         help="the workers see --root at PATH on a disk they share with "
                              "this machine: runs are written there, nothing is copied "
                              "(default: each run folder is shipped back here)")


def ray_options(args: argparse.Namespace, prog: str) -> tuple[dict | None, str | None]:
    """The runtime environment file read and ``--address`` checked, or (None, message)."""
    if args.cpus_per_run <= 0:
        return None, f"{prog}: --cpus-per-run must be > 0, got {args.cpus_per_run:g}"
    try:
        if args.address is not None:
            parse_address(args.address)
        env = yaml.safe_load(Path(args.runtime_env).read_text()) if args.runtime_env else {}
    except (ValueError, OSError, yaml.YAMLError) as exc:
        return None, f"{prog}: {' '.join(str(exc).split())}"
    if not isinstance(env, dict):
        return None, (f"{prog}: {args.runtime_env}: expected a mapping (a Ray runtime "
                      f"environment: pip, env_vars, working_dir, ...)")
    return env, None


