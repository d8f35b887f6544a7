"""``viewer``: watch the UR5e in a web browser, live from the contract topics or from a
recording.

Live (default): subscribes to ``joint_states``, ``pccl/ee_pose``, ``pccl/goal``,
``pccl/epsilon`` and ``pccl/reach_result`` in --namespace and draws the arm from the
project's URDF, the goal and the tool as frames, the current epsilon and each reach result
as it comes. It publishes nothing, so it runs beside ``train``, ``serve`` or a real arm's
bridge without changing what they do (start it with the same ROS_DOMAIN_ID).

Playback (--bag): plays a recording written by ``evaluate``, ``serve`` or ``train
--record-bag`` (the rosbag2 folder or its .mcap) at its own speed, with a time slider,
play/pause and a speed factor. No ROS needed.

The page's address is printed at start; open it in any browser. --host 0.0.0.0 serves it
to other machines too (anyone who can reach the port sees the arm: see docs/security.md).
"""

from __future__ import annotations

import argparse
import socket
import sys
import threading
from pathlib import Path

from pccl_msgs_py.exit_codes import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    sigterm_as_interrupt,
)


def port(text: str) -> int:
    """An argparse type: a TCP port 0..65535 (0 = any free one)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a port number") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="viewer", allow_abbrev=False, description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Examples:\n  viewer                         # live, beside train or serve\n"
               "  viewer --bag runs/eval-bag     # play a recording\n"
               "Exit codes: 2 bad arguments or an unreadable recording, 130 stopped by "
               "SIGINT/SIGTERM (its normal end; docs/exit-codes.md).")
    p.add_argument("--bag", metavar="DIR|FILE.mcap",
                   help="play this recording instead of watching the live topics")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve the page on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=port, default=8080,
                   help="TCP port (default 8080; taken -> the next free one; 0 = any)")
    p.add_argument("--namespace", default="",
                   help="live: namespace of the contract topics, e.g. /arm_left")
    p.add_argument("--speed", type=float, default=1.0,
                   help="playback: speed factor (default 1 = as recorded)")
    p.add_argument("--loop", action="store_true", help="playback: start over at the end")
    return p


def fail(message: str) -> int:
    print(f"viewer: {message}", file=sys.stderr)
    return EXIT_USAGE


def main(argv: list[str] | None = None) -> int:
    """Serve the page until Ctrl-C or SIGTERM.

    Returns:
        The exit status (``pccl_msgs_py.exit_codes``).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    args = build_parser().parse_args(argv[:split])
    if not 0.05 <= args.speed <= 20:
        return fail(f"--speed must be in 0.05..20, got {args.speed}")
    try:
        socket.getaddrinfo(args.host, args.port)
    except (socket.gaierror, UnicodeError) as exc:
        return fail(f"--host {args.host}: {exc}")

    timeline = None
    if args.bag is not None:
        from pccl_msgs_py.bags import BagError
        from pccl_sim_bridge.viewer.playback import Timeline

        try:
            timeline = Timeline(Path(args.bag))
        except BagError as exc:
            return fail(str(exc))
    try:
        with sigterm_as_interrupt():
            return _serve(args, argv[split:], timeline)
    except KeyboardInterrupt:
        print("viewer: stopped", file=sys.stderr)
        return EXIT_INTERRUPTED


def _serve(args: argparse.Namespace, ros_args: list[str], timeline: object) -> int:
    import viser

    from pccl_sim_bridge.viewer.display import ArmDisplay
    from pccl_sim_bridge.viewer.scene import ArmScene

    try:
        server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
    except OSError as exc:
        return fail(f"cannot serve on {args.host}:{args.port}: {exc}")
    try:
        title = (f"UR5e, recording {Path(args.bag).name}" if timeline is not None
                 else f"UR5e, live on '{args.namespace or '/'}'")
        display = ArmDisplay(server, ArmScene(), title)
        shown = "[::1]" if args.host == "::1" else args.host
        print(f"viewer: open http://{shown}:{server.get_port()} in a browser "
              f"({'playing ' + args.bag if timeline is not None else 'live topics'}; "
              "Ctrl-C stops)", flush=True)
        if timeline is not None:
            from pccl_sim_bridge.viewer.playback import play

            play(display, timeline, args.speed, args.loop, threading.Event().is_set)
            return EXIT_OK
        return _live(display, args.namespace, ros_args)
    finally:
        server.stop()


def _live(display: object, namespace: str, ros_args: list[str]) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from pccl_msgs_py.spinning import make_executor
    from pccl_sim_bridge.viewer.node import REDRAW_S, ViewerNode

    rclpy.init(args=["viewer", *ros_args])
    node = None
    try:
        node = ViewerNode(display, namespace=namespace)
        executor = make_executor(node)
        while rclpy.ok():
            try:
                executor.spin_once(timeout_sec=REDRAW_S / 2)
            except ExternalShutdownException:
                break
            node.redraw_if_due()
        return EXIT_INTERRUPTED  # the context shuts down only on a signal
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
