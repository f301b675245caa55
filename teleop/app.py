"""``python -m teleop``: fly an arm from a keyboard, SpaceMouse or gamepad, or run a script.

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

import mujoco
import mujoco.viewer

from controller import DLSController, QPController, Robot, TeleopIKError

from .camera import workspace_camera
from .cli_args import (
    add_controller_options,
    bind_address,
    fraction,
    mp4_path,
    port_number,
    positive,
    positive_int,
)
from .devices import DEVICES, CommandSource, DeviceError, ScriptSource
from .devices.browser import BrowserControl, BrowserSource
from .devices.pick_demo import PickDemoSource
from .episodes import Episodes
from .gc_pauses import frozen_setup
from .hud import TextOverlay, draw_markers, hud_lines
from .keymap import bindings_text
from .outputs import FIGURE_FORMATS, OutputError, check_writable
from .pacing import pacer
from .plants import PLANTS, FrankyPlant, Plant, PlantError
from .plot import plot_condition, summary_lines
from .record import record_video
from .scenes import SCENES, PickCube, Scene, scene_robot
from .scripts import SCRIPTS, from_log
from .session import Session
from .session_log import load_log, with_suffix
from .viewer_flags import ViewerFlags
from .web import DEFAULT_BIND, AccessPolicy, WebServerError, WebView, run_web

DEFAULT_PLOT = "figures/day3_jacobian_condition.png"


class SessionTerminated(BaseException):
    """SIGTERM arrived: end the session and write its outputs. Not an ``Exception``
    (like KeyboardInterrupt): no ``except Exception`` on the way may swallow it (one
    around franky's gripper connect did, and the session flew on to its end).
    """


def build_parser() -> argparse.ArgumentParser:
    """The command line (these flag names are a stable interface)."""
    p = argparse.ArgumentParser(
        prog="python -m teleop",
        description="Keyboard teleop of a robot arm with a limit-safe mink QP (or plain DLS).",
        epilog="Keys:\n" + bindings_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--controller", choices=["qp", "dls"], default="qp", help="start controller")
    p.add_argument(
        "--device",
        choices=sorted(DEVICES),
        default=None,
        help="input device (default keyboard; see the README for each device's map)",
    )
    p.add_argument(
        "--headless",
        action="store_true",
        help="run the device loop in real time without the viewer (no display needed)",
    )
    p.add_argument(
        "--web",
        action="store_true",
        help="fly the arm from a browser: serve the page on --bind:--port (no display needed)",
    )
    p.add_argument("--port", type=port_number, default=8080, help="--web: the port (8080)")
    p.add_argument(
        "--bind",
        type=bind_address,
        default=None,
        help=f"--web: listen on this address instead of {DEFAULT_BIND} (the URL then carries "
        "a random token that every request must present)",
    )
    p.add_argument(
        "--scene",
        choices=sorted(SCENES),
        default=None,
        help="a task scene for demonstrations (needs --sim physics): episodes end with "
        "Enter (success), Backspace (failure), Delete (discard)",
    )
    p.add_argument("--task", default=None, help="--scene: the task's words in the dataset")
    p.add_argument("--seed", type=int, default=0, help="--scene: seed of the object poses (0)")
    p.add_argument(
        "--episodes",
        type=positive_int,
        default=3,
        help="--script pick: how many scripted pick-and-place episodes (3)",
    )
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
    p.add_argument(
        "--plant",
        choices=sorted(PLANTS),
        default=None,
        help="what the controller drives (default: --sim's simulation); franky: a Franka "
        "arm at --host (or franky-sim)",
    )
    p.add_argument("--host", default=None, help="the robot's (FCI) address for --plant franky")
    p.add_argument(
        "--no-realtime",
        action="store_true",
        help="franky without a realtime kernel (franky-sim, a test machine; not a real arm)",
    )
    p.add_argument(
        "--allow-dls-on-robot",
        action="store_true",
        help="allow --controller dls on a real arm (plain DLS leaves the joint range: its "
        "commands then pass the same limit filter)",
    )
    p.add_argument(
        "--tracking-threshold",
        type=positive,
        default=0.05,
        help="stop a real arm whose measured joints leave the reference by more [rad] (0.05)",
    )
    p.add_argument(
        "--dynamics-factor",
        type=fraction,
        default=0.5,
        help="fraction of the published velocity and acceleration limits used on a real arm "
        "(franky's relative dynamics factor; default 0.5)",
    )
    p.add_argument("--unsafe-no-limit-filter", action="store_true", help=argparse.SUPPRESS)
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


def resolve_script(
    spec: str, robot: Robot, rate: float, scene: Scene | None = None, episodes: int = 3
) -> CommandSource:
    """A named script, the scripted pick (``pick``, in a scene), or a session log to
    replay (its device and raw axes carried through).
    """
    if spec == "pick":
        if not isinstance(scene, PickCube):
            raise TeleopIKError("--script pick flies --scene pick_cube: add --scene pick_cube")
        return PickDemoSource(scene.params, robot.spec.gripper, rate, episodes)
    if spec in SCRIPTS:
        return ScriptSource(SCRIPTS[spec](rate))
    path = pathlib.Path(spec)
    if path.suffix or path.exists():
        log = load_log(path, robot=robot.name)
        if abs(float(log.meta.get("rate", rate)) - rate) > 1e-9:
            raise TeleopIKError(
                f"{path} was recorded at {log.meta['rate']} Hz: pass --rate {log.meta['rate']}"
            )
        recorded, current = log.meta.get("scene"), None if scene is None else scene.name
        if recorded != current:  # the same commands in another world: say so
            was = f"in --scene {recorded}" if recorded else "without a scene"
            now = f"in --scene {current}" if current else "without it"
            print(f"teleop: note: {path} was recorded {was}; replaying its commands {now}",
                  file=sys.stderr)  # fmt: skip
        raw_names = tuple(log.meta.get("raw_names", ()))
        return ScriptSource(
            from_log(log), device=log.meta.get("device", "script"), raw_names=raw_names
        )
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


def run_scripted(session: Session, duration: float | None, fault_after: int | None = None) -> str:
    """Drive the session from a script (as fast as it computes on a simulation, in real
    time on a real arm); return the end reason.
    """
    source = session.source
    n = len(source) if duration is None else min(len(source), round(duration / session.dt))
    real = session.plant.is_real
    limiter = pacer(session.plant, 1.0 / session.dt) if real else None
    for i in range(n):
        if fault_after is not None and i >= fault_after:
            raise RuntimeError(f"injected fault after {fault_after} ticks (--inject-fault)")
        session.tick()
        if session.state.quit_requested:
            return "quit"
        if source.finished:
            return "script end"
        if limiter is not None:
            limiter.sleep()
    return "script end" if n == len(source) else "duration"


def run_headless(session: Session, duration: float | None, rate: float) -> str:
    """A device in real time at ``rate`` Hz without a viewer; return the end reason."""
    limiter = pacer(session.plant, rate)
    t_end = None if duration is None else time.monotonic() + duration
    while t_end is None or time.monotonic() < t_end:
        session.tick()
        if session.state.quit_requested:
            return "quit"
        limiter.sleep()
    return "duration"


def run_interactive(session: Session, viewer, duration: float | None, rate: float) -> str:
    """The device loop at ``rate`` Hz in the passive viewer; return the end reason."""
    limiter = pacer(session.plant, rate)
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
            r = session.tick()
            if session.state.quit_requested:
                reason = "esc" if session.source.name == "keyboard" else "quit"
                break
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
                    (None, mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT, keys_text, None),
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


def output_paths(args: argparse.Namespace) -> dict[str, pathlib.Path]:
    """Every file the session will write, by what it is."""
    log = args.log or f"sessions/session-{datetime.datetime.now():%Y%m%d-%H%M%S}"
    paths = {"log": with_suffix(log), "figure": pathlib.Path(args.plot)}
    if args.record:
        paths["video"] = pathlib.Path(args.record)
    return paths


def write_outputs(
    session: Session, paths: dict[str, pathlib.Path], rate: float, reason: str
) -> bool:
    """Log, figure, summary and video; each is attempted even if another fails.

    Returns:
        True if every output was written.

    """
    session.log.meta["end_reason"] = reason
    if len(session.log) == 0:
        print("teleop: the session ended before its first tick; nothing to write", file=sys.stderr)
        return True
    ok = True
    try:
        print(f"Wrote {session.log.save(paths['log'])}")
    except OSError as exc:
        print(f"teleop: error: cannot write the log: {exc}", file=sys.stderr)
        ok = False
    arrays = session.log.arrays()
    try:
        plot_condition(arrays["t"], arrays["cond"], arrays["controller"], paths["figure"])
        print(f"Wrote {paths['figure']}")
    except (OSError, ValueError) as exc:
        print(f"teleop: error: cannot write the figure: {exc}", file=sys.stderr)
        ok = False
    for line in summary_lines(arrays["cond"], session.dt):
        print(line)
    if "video" in paths:
        try:
            print(f"Wrote {record_video(session.robot, arrays, rate, paths['video'])}")
        except (TeleopIKError, OSError) as exc:
            print(f"teleop: error: cannot write the video: {exc}", file=sys.stderr)
            ok = False
    return ok


def _on_sigterm(signum, frame):
    raise SessionTerminated


def make_source(
    args: argparse.Namespace, robot: Robot, scene: Scene | None = None
) -> CommandSource:
    """The command source the flags ask for (a script, the page, or an interactive device)."""
    if args.script:
        if args.web or args.device:
            flag = "--web" if args.web else "--device"
            raise TeleopIKError(f"{flag} is a command source, so is --script: drop one")
        return resolve_script(args.script, robot, args.rate, scene, args.episodes)
    if args.web:
        if args.device:
            raise TeleopIKError("--web is the command source (the page): drop --device")
        return BrowserSource(BrowserControl())
    if not args.headless:
        check_display()
    return DEVICES[args.device or "keyboard"]()


def scene_observer(session: Session, scene: PickCube):
    """What the scripted pick sees each tick: the measured TCP pose and the cube's pose."""
    robot, plant = session.robot, session.plant

    def observe():
        data = plant.data
        p_cube, yaw = scene.cube_pose(plant.model, data)
        R_world_tcp = data.site_xmat[robot.tcp_site_id].reshape(3, 3).copy()
        return data.site_xpos[robot.tcp_site_id].copy(), R_world_tcp, p_cube, yaw

    return observe


def make_plant(args: argparse.Namespace, robot: Robot) -> Plant:
    """The plant the flags ask for; refuses unsafe combinations before anything moves."""
    name = args.plant or args.sim
    if name != "franky":
        if args.host:
            raise TeleopIKError(
                f"--host is the robot's address for --plant franky (this session's plant is "
                f"{name}); the browser page listens on --bind"
            )
        return PLANTS[name](robot)
    if not args.host:
        raise TeleopIKError("--plant franky needs --host ADDRESS (franky-sim: --host 127.0.0.1)")
    if args.controller == "dls" and not args.allow_dls_on_robot:
        raise TeleopIKError(
            "plain DLS on a real arm leaves the joint range (see the A/B table): use the QP, "
            "or pass --allow-dls-on-robot to send it through the limit filter"
        )
    return FrankyPlant(
        robot,
        args.host,
        realtime=not args.no_realtime,
        limit_filter=not args.unsafe_no_limit_filter,
        tracking_threshold=args.tracking_threshold,
        dynamics_factor=args.dynamics_factor,
    )


def run(args: argparse.Namespace) -> tuple[int, object]:
    """Run a session; return (exit code, viewer or None). SIGTERM must raise
    :class:`SessionTerminated` meanwhile (:func:`main` installs the handler).
    """
    scene = None
    if args.scene:
        if (args.plant or args.sim) != "physics":
            raise TeleopIKError(f"--scene {args.scene} runs in physics: add --sim physics")
        scene = SCENES[args.scene].for_robot(args.robot)
    robot = scene_robot(args.robot, args.scene)
    paths = output_paths(args)
    for what, path in paths.items():
        check_writable(path, what, FIGURE_FORMATS if what == "figure" else None)
    plant = make_plant(args, robot)
    source = make_source(args, robot, scene)
    viewer = None
    web = None
    if isinstance(source, BrowserSource):  # bind before anything moves
        web = WebView(
            robot,
            source.control,
            args.bind or DEFAULT_BIND,
            args.port,
            AccessPolicy.for_bind(args.bind is not None),
        )
        web.start()
    try:
        plant.start()
    except BaseException:
        if web is not None:
            web.stop()
        raise
    robot = plant.robot  # a real arm's client may tighten the limits
    try:
        source.start()
        session = Session(
            robot,
            make_controllers(robot, args),
            active=args.controller,
            source=source,
            rate=args.rate,
            plant=plant,
            meta={
                "plant": plant.mode,
                "controller": args.controller,
                "solver": args.solver,
                "damping": args.damping,
                "lm_damping": args.lm_damping,
                "script": args.script,
            },
            episodes=None
            if scene is None
            else Episodes(scene, args.task or scene.task, seed=args.seed),
        )
        if isinstance(source, PickDemoSource):
            source.observe = scene_observer(session, scene)
    except BaseException:
        plant.stop()
        source.stop()
        if web is not None:
            web.stop()
        raise
    code, reason = 0, "error"
    with frozen_setup():  # no full garbage collection over the setup inside the loop
        try:
            if args.script:
                reason = run_scripted(session, args.duration, args.inject_fault)
            elif web is not None:
                print(f"Teleop ready (browser): open {web.url}", flush=True)
                if args.bind is None:
                    print(
                        f"  from a laptop: ssh -N -L {web.gateway.port}:127.0.0.1:{web.gateway.port}"
                        f" USER@THIS_HOST, then open http://localhost:{web.gateway.port}/",
                        flush=True,
                    )
                reason = run_web(session, web, args.duration, args.rate)
            elif args.headless:
                print(f"Teleop ready ({source.name}, headless).", flush=True)
                reason = run_headless(session, args.duration, args.rate)
            else:
                print(f"Teleop ready ({source.name}). Keys:\n" + bindings_text(), flush=True)
                viewer = mujoco.viewer.launch_passive(
                    robot.model, session.plant.data, show_left_ui=False, show_right_ui=False
                )
                with viewer.lock():
                    workspace_camera(robot, viewer.cam)
                reason = run_interactive(session, viewer, args.duration, args.rate)
        except KeyboardInterrupt:
            code, reason = 130, "ctrl-c"
        except SessionTerminated:
            code, reason = 143, "sigterm"
        except PlantError as exc:
            code, reason = 3, str(exc)
            print(f"teleop: error: {exc}", file=sys.stderr)
        except Exception as exc:
            code, reason = 1, f"error: {exc}"
            print(
                f"teleop: error in the control loop: {type(exc).__name__}: {exc}", file=sys.stderr
            )
        finally:
            try:
                plant.stop()  # a real arm is brought to rest before anything else
            except Exception as exc:
                print(f"teleop: error: stopping the {plant.mode} plant: {exc}", file=sys.stderr)
                code = code or 3
            source.stop()
            session.close()
            if web is not None:
                session.log.meta["browser"] = vars(source.control.stats) | {
                    "refused": web.gateway.refused
                }
                web.stop()
            if not write_outputs(session, paths, args.rate, reason) and code == 0:
                code = 1
            print(f"Session ended: {reason}", flush=True)
    return code, viewer


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (0 on ESC, window close, end of script)."""
    args = build_parser().parse_args(argv)
    viewer = None
    # Before anything slow, so no signal is lost; the caller's handler is back on return,
    # so a process that ran a session in-process (tests, notebooks) and then forks
    # workers does not hand them a handler that raises.
    previous_sigterm = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        code, viewer = run(args)
    except OutputError as exc:
        print(f"teleop: error: {exc}", file=sys.stderr)
        code = 2
    except (DeviceError, PlantError, WebServerError) as exc:
        print(f"teleop: error: {exc}", file=sys.stderr)
        code = 2
    except TeleopIKError as exc:
        print(f"teleop: error: {exc}", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        code = 130
    except SessionTerminated:
        code = 143
    finally:
        signal.signal(signal.SIGTERM, previous_sigterm)
    if viewer is not None:
        # Outputs are written. Close the window deliberately and skip interpreter
        # teardown: glfw.terminate at exit can segfault (mujoco#790).
        viewer.close()
        time.sleep(0.2)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
