"""``python -m teleop``: fly an arm from the keyboard, or run a script headless.

Every session ends by writing its log and its cond(J) figure and printing the Day 3
lab's summary lines, whether it ends by ESC, window close, ``--duration``, the end
of a script, Ctrl-C, SIGTERM or an error.
"""

from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import signal
import sys
import time

from controller import DLSController, QPController, Robot, TeleopIKError, load_robot

from .cli_args import add_controller_options, mp4_path, positive
from .keymap import Action, actions_from_keys, bindings_text
from .plant import Plant
from .plot import plot_condition, summary_lines
from .scripts import SCRIPTS, ScriptTick, from_log
from .session import Session
from .session_log import load_log

DEFAULT_PLOT = "figures/day3_jacobian_condition.png"


class SessionTerminated(Exception):
    """SIGTERM arrived: end the session and write its outputs."""


def build_parser() -> argparse.ArgumentParser:
    """The command line (these flag names are a stable interface)."""
    p = argparse.ArgumentParser(
        prog="python -m teleop",
        description="Keyboard teleop of a robot arm with a limit-safe mink QP (or plain DLS).",
        epilog="Keys:\n" + bindings_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--controller", choices=["qp", "dls"], default="qp", help="start controller")
    add_controller_options(p)
    p.add_argument("--duration", type=positive, default=None, help="stop after this many seconds")
    p.add_argument("--plot", default=DEFAULT_PLOT, help=f"cond(J) figure (default {DEFAULT_PLOT})")
    p.add_argument(
        "--log",
        default=None,
        help="session log path (.npz added if no extension; default sessions/...)",
    )
    p.add_argument(
        "--script",
        default=None,
        metavar="NAME_OR_LOG",
        help=f"headless: a named script ({', '.join(SCRIPTS)}) or a session log to replay",
    )
    p.add_argument(
        "--record",
        type=mp4_path,
        default=None,
        metavar="PATH.mp4",
        help="render an offscreen video of the session (HUD burned in)",
    )
    # Test hook: raise inside the scripted loop after N ticks (outputs must still be written).
    p.add_argument("--inject-fault", type=int, default=None, help=argparse.SUPPRESS)
    return p


def make_controllers(robot: Robot, args: argparse.Namespace) -> dict:
    """Both controllers with the same lambda equivalent (QP damping = lambda^2)."""
    return {
        "qp": QPController(
            robot, solver=args.solver, damping=args.damping**2, lm_damping=args.lm_damping
        ),
        "dls": DLSController(robot, damping=args.damping),
    }


def resolve_script(spec: str, robot: Robot, rate: float) -> list[ScriptTick]:
    """A named script, or the ticks of a session log to replay."""
    if spec in SCRIPTS:
        return SCRIPTS[spec](rate)
    path = pathlib.Path(spec)
    if path.suffix or path.exists():
        log = load_log(path, robot=robot.name)
        if abs(float(log.meta.get("rate", rate)) - rate) > 1e-9:
            raise TeleopIKError(
                f"{path} was recorded at {log.meta['rate']} Hz: pass --rate {log.meta['rate']}"
            )
        return from_log(log)
    raise TeleopIKError(
        f"unknown script {spec!r}; choose one of {', '.join(SCRIPTS)} or a log path"
    )


def check_display() -> None:
    """Raise a clear error if no display can show the viewer."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise TeleopIKError(
            "no display (DISPLAY is not set): run headless with "
            "'python -m teleop --script day3', or start an X server (e.g. Xvfb :1 & DISPLAY=:1)"
        )


def run_scripted(
    session: Session,
    ticks: list[ScriptTick],
    duration: float | None,
    fault_after: int | None = None,
) -> str:
    """Drive the session from a script as fast as it computes; return the end reason."""
    n = len(ticks) if duration is None else min(len(ticks), round(duration / session.dt))
    for i, tick in enumerate(ticks[:n]):
        if fault_after is not None and i >= fault_after:
            raise RuntimeError(f"injected fault after {fault_after} ticks (--inject-fault)")
        session.tick(tick.held, tick.actions, tick.twist, tick.fresh)
    return "script end" if n == len(ticks) else "duration"


def run_interactive(session: Session, viewer, keyboard, duration: float | None, rate: float) -> str:
    """The keyboard loop at ``rate`` Hz in the passive viewer; return the end reason."""
    import mujoco
    from loop_rate_limiters import RateLimiter

    from .hud import TextOverlay, draw_markers, hud_lines
    from .viewer_flags import ViewerFlags

    limiter = RateLimiter(frequency=rate, warn=False)
    flags = ViewerFlags.capture(viewer)
    session.log.meta["viewer_flags_start"] = flags.as_list()
    robot = session.robot
    keys_text = bindings_text()
    t_end = None if duration is None else time.monotonic() + duration
    reason = "window closed"
    overlay = TextOverlay(viewer)
    try:
        while viewer.is_running():
            if t_end is not None and time.monotonic() >= t_end:
                reason = "duration"
                break
            held, pressed = keyboard.snapshot()
            actions = actions_from_keys(pressed)
            if Action.QUIT in actions or "esc" in held:
                reason = "esc"
                break
            # A dead listener thread delivers nothing fresh: the controller repeats the
            # last command for its timeout (0.1 s), then stops the arm.
            r = session.tick(held if keyboard.alive else (), actions, fresh=keyboard.alive)
            ctrl = session.controller
            jacp = ctrl.tcp_jacobian()[:3]
            solver = getattr(ctrl, "solver", "")
            labels, values = hud_lines(session.state, r, solver)
            with viewer.lock():
                flags.restore(viewer)
                viewer.user_scn.ngeom = 0
                draw_markers(
                    viewer.user_scn,
                    r.target,
                    session.plant.data.site_xpos[robot.tcp_site_id],
                    jacp,
                    r.cond,
                )
            overlay.post(
                [
                    (
                        mujoco.mjtFontScale.mjFONTSCALE_150,
                        mujoco.mjtGridPos.mjGRID_TOPLEFT,
                        labels,
                        values,
                    ),
                    (None, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, keys_text, None),
                ]
            )
            viewer.sync()
            limiter.sleep()
    finally:
        overlay.close()
        with viewer.lock():
            flags.restore(viewer)
        session.log.meta["viewer_flags_end"] = ViewerFlags.capture(viewer).as_list()
        session.log.meta["viewer_flag_restores"] = flags.restores
    return reason


def write_outputs(session: Session, args: argparse.Namespace, reason: str) -> None:
    """Log, figure and summary; each is attempted even if another fails."""
    session.log.meta["end_reason"] = reason
    if len(session.log) == 0:
        print("teleop: the session ended before its first tick; nothing to write", file=sys.stderr)
        return
    log_path = args.log or f"sessions/session-{datetime.datetime.now():%Y%m%d-%H%M%S}"
    try:
        written = session.log.save(log_path)
        print(f"Wrote {written}")
    except OSError as exc:
        print(f"teleop: error: cannot write the log: {exc}", file=sys.stderr)
    arrays = session.log.arrays()
    try:
        plot_condition(arrays["t"], arrays["cond"], arrays["controller"], args.plot)
        print(f"Wrote {args.plot}")
    except (OSError, ValueError) as exc:
        print(f"teleop: error: cannot write the figure: {exc}", file=sys.stderr)
    for line in summary_lines(arrays["cond"], session.dt):
        print(line)
    if args.record:
        from .record import record_video

        try:
            print(f"Wrote {record_video(session.robot, arrays, args.rate, args.record)}")
        except TeleopIKError as exc:
            print(f"teleop: error: {exc}", file=sys.stderr)


def _on_sigterm(signum, frame):
    raise SessionTerminated


def run(args: argparse.Namespace) -> tuple[int, object]:
    """Run a session; return (exit code, viewer or None)."""
    robot = load_robot(args.robot)
    ticks = resolve_script(args.script, robot, args.rate) if args.script else None
    keyboard = viewer = None
    if ticks is None:
        check_display()
        from .keyboard import KeyboardInput

        keyboard = KeyboardInput()
        keyboard.start()
    controllers = make_controllers(robot, args)
    session = Session(
        robot,
        controllers,
        active=args.controller,
        rate=args.rate,
        plant=Plant(robot, args.sim),
        meta={
            "controller": args.controller,
            "solver": args.solver,
            "damping": args.damping,
            "lm_damping": args.lm_damping,
            "script": args.script,
        },
    )
    signal.signal(signal.SIGTERM, _on_sigterm)
    code, reason = 0, "error"
    try:
        if ticks is not None:
            reason = run_scripted(session, ticks, args.duration, args.inject_fault)
        else:
            import mujoco.viewer

            print("Teleop ready. Keys:\n" + bindings_text(), flush=True)
            viewer = mujoco.viewer.launch_passive(
                robot.model, session.plant.data, show_left_ui=False, show_right_ui=False
            )
            with viewer.lock():
                cam = viewer.cam
                cam.lookat[:] = [0.35, 0.0, 0.45]
                cam.distance, cam.azimuth, cam.elevation = 2.0, 145.0, -20.0
            reason = run_interactive(session, viewer, keyboard, args.duration, args.rate)
    except KeyboardInterrupt:
        code, reason = 130, "ctrl-c"
    except SessionTerminated:
        code, reason = 143, "sigterm"
    except Exception as exc:
        code, reason = 1, f"error: {exc}"
        print(f"teleop: error in the control loop: {type(exc).__name__}: {exc}", file=sys.stderr)
    finally:
        if keyboard is not None:
            keyboard.stop()
        write_outputs(session, args, reason)
        print(f"Session ended: {reason}", flush=True)
    return code, viewer


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (0 on ESC, window close, end of script)."""
    args = build_parser().parse_args(argv)
    viewer = None
    try:
        code, viewer = run(args)
    except TeleopIKError as exc:
        print(f"teleop: error: {exc}", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        code = 130
    if viewer is not None:
        # Outputs are written. Close the window deliberately and skip interpreter
        # teardown: glfw.terminate at exit can segfault (mujoco#790).
        viewer.close()
        time.sleep(0.2)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
