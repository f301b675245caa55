"""``python -m teleop.robot_check``: fly a scripted session on franky-sim and check it.

Starts a headless franky-sim server in this process on a loopback address, records the
arm's state at the simulator's 1 kHz, runs ``python -m teleop --robot fr3 --plant franky``
on it (the ``robot_check`` script: circle, stretch into the singularity, a yaw into joint
7's limit, a stalled input) and reports, from the recorded trajectory, the margins to
Franka's published limits (``teleop.limit_check``), the TCP tracking error and the
command-to-motion latency. Run it before flying a real FR3 with new settings.
"""

from __future__ import annotations

import argparse
import ipaddress
import pathlib
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from controller import Robot, TeleopIKError, load_robot

from .limit_check import LimitReport, check_trajectory
from .session_log import load_log

try:
    import franky_sim
    from franky_sim.franka_server import NonBlockingReceiver
    from franky_sim.mujoco_simulator import MujocoSimulator
except ImportError:
    franky_sim = None


@dataclass
class Recording:
    """The simulated arm's state at every simulator tick."""

    wall: list[float] = field(default_factory=list)
    sim_time: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    dq: list[np.ndarray] = field(default_factory=list)
    dq_d: list[np.ndarray] = field(default_factory=list)
    """The commanded joint velocities franky sent for that tick (libfranka's ``dq_d``):
    the signal Franka's limits are stated for, and that a robot checks. NaN on ticks
    without a velocity motion (idle, or the robot's own stop after an abort): each
    motion is checked on its own."""
    fresh: list[bool] = field(default_factory=list)
    """Whether franky's packet for that tick arrived (False: franky-sim repeated the last
    command, the client's packet was late)."""
    lock: threading.Lock = field(default_factory=threading.Lock)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(wall [s], sim time [s], measured q (N,7), measured dq (N,7))."""
        with self.lock:
            return (
                np.array(self.wall),
                np.array(self.sim_time),
                np.array(self.q),
                np.array(self.dq),
            )

    def commanded(self) -> tuple[np.ndarray, np.ndarray]:
        """The commanded joint velocities dq_d (N,7) [rad/s] and which ticks carried a
        new packet (N,).
        """
        with self.lock:
            return np.array(self.dq_d), np.array(self.fresh, dtype=bool)


LOCKSTEP_WAIT_S = 0.05
"""How long a lockstep tick waits for franky's packet [s]: far beyond a loaded host's
slips (41 ms the longest tick measured on a host 3x slower than usual), short enough that
a client gone quiet (its motion ended, or it died) only slows the simulator."""


_UDP_SOCKET = "_FrankaServer__udp_socket"
"""franky-sim's robot server keeps its UDP socket (franky's packets) private."""
_UDP_STATE = (
    "_FrankaServer__client_udp_port",
    _UDP_SOCKET,
    "_FrankaServer__udp_receiver",
    "_FrankaServer__message_id",
)
"""What franky-sim's ``_setup_udp_connection`` sets when franky connects (1.0.4)."""
_GRIPPER_SERVER = "_FrankaRobotServer__gripper_server"
"""An arm's gripper server (franky's ``Gripper``, port 1338; None without a hand)."""


def udp_servers(robot_servers) -> list | None:
    """franky-sim's servers that open a UDP socket when franky connects: each arm's and
    its gripper's (None if one of them, or a field its UDP setup writes, is not where the
    check looks for it).
    """
    servers = []
    for rs in robot_servers:
        if not hasattr(rs, _GRIPPER_SERVER):
            return None
        gripper = getattr(rs, _GRIPPER_SERVER)
        servers += [rs] if gripper is None else [rs, gripper]
    if not all(hasattr(server, name) for server in servers for name in _UDP_STATE):
        return None
    return servers


def bind_udp_to_host(server, host: str) -> None:
    """Make a franky-sim server (an arm's or a hand's) open its UDP socket on ``host``
    when franky connects.

    franky-sim (1.0.4) binds it to every interface (``0.0.0.0``, a free port), and it
    reads a command from any sender. This sets what its ``_setup_udp_connection`` sets,
    with the socket bound to ``host`` (the loopback address its TCP listener has): the
    state goes out from there, and franky answers there.
    """

    def setup_udp_connection(network_udp_port: int) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((host, 0))
        sock.setblocking(False)
        state = (network_udp_port, sock, NonBlockingReceiver(sock), 0)
        for name, value in zip(_UDP_STATE, state, strict=True):
            setattr(server, name, value)

    server._setup_udp_connection = setup_udp_connection


def wait_for_packets(robot_servers, timeout: float) -> None:
    """Until a connected robot server's UDP socket has a packet to read (the check
    serves one arm), or ``timeout`` [s].
    """
    socks = [s for s in (getattr(rs, _UDP_SOCKET) for rs in robot_servers) if s is not None]
    if socks:
        select.select(socks, [], [], timeout)


class FrankySim:
    """A franky-sim server (MuJoCo, headless) on ``host``, recording every tick.

    It ticks at 1 kHz of wall time, as a real FR3 does. A host that cannot answer every
    tick in time (no realtime kernel, a loaded machine) makes franky-sim repeat the last
    packet, and the packets after it carry the slip. With ``lockstep`` each tick of a
    motion first waits for franky's packet (up to ``LOCKSTEP_WAIT_S``), and the simulator
    slows down instead: franky and the session run on the simulator's clock, so the
    command they send, and every limit judged on it, is the one a host that kept up sends.
    Its TCP listeners (the arm's, the hand's) and the UDP sockets franky's packets come to
    are all on ``host``.
    """

    def __init__(self, host: str = "127.0.0.1", lockstep: bool = False):
        if franky_sim is None:
            raise TeleopIKError("the robot check needs franky-sim: pip install franky-sim")
        self.host = host
        self.lockstep = lockstep
        self.recording = Recording()
        self._sim = None
        self._server = None

    def __enter__(self) -> FrankySim:
        recording = self.recording
        lockstep = self.lockstep

        commanded = [np.full(7, np.nan), True]

        class _Recorder(franky_sim.SimulationServer):
            def run_once(self, realtime=True):
                if lockstep and not np.isnan(commanded[0][0]):  # the last tick was in a motion
                    wait_for_packets(self.robot_servers, LOCKSTEP_WAIT_S)
                commanded[:] = [np.full(7, np.nan), True]  # no velocity motion this tick
                super().run_once(realtime)
                data = self.sim.robots[0].data
                dq_d, fresh = commanded
                with recording.lock:
                    recording.wall.append(time.monotonic())
                    recording.sim_time.append(float(data.time))
                    recording.q.append(data.qpos[:7].copy())
                    recording.dq.append(data.qvel[:7].copy())
                    recording.dq_d.append(dq_d)
                    recording.fresh.append(fresh)

        self._sim = MujocoSimulator(enable_visualization=False)
        self._sim.__enter__()
        self._sim.add_robot()
        arm = self._sim.robots[0]
        servo = arm.joint_velocity_control

        def velocity_control(target_dq, has_new_command=True):
            # What franky sent for this tick (or the last packet again, if none arrived).
            commanded[:] = [np.array(target_dq, float), bool(has_new_command)]
            servo(target_dq, has_new_command)

        arm.joint_velocity_control = velocity_control
        self._server = _Recorder(self._sim, hostname_candidates=[self.host])
        self._server.init()
        servers = udp_servers(self._server.robot_servers)
        if servers is None:
            self.stop()
            raise TeleopIKError(
                "this franky-sim keeps franky's UDP sockets where the check can neither "
                f"bind them to {self.host} (they would take packets from any interface) "
                "nor wait on them in lockstep: pip install 'franky-sim==1.0.4' (the "
                "version it was written against)"
            )
        for server in servers:
            bind_udp_to_host(server, self.host)
        self._server.run_async()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop the server (idempotent; a running client loses its connection)."""
        server, self._server = self._server, None
        if server is not None:
            server.cleanup()
            self._sim.__exit__(None, None, None)


SETTLE_TICKS = 4
"""Ticks after a late packet that the command check skips. Measured on franky-sim with a
loaded host (two recordings with two soaks beside it, 365 and 395 late ticks in 46,000):
the command read 0.93-1.09 a_max judged on every packet, 0.88-0.90 skipping one tick
after each late one, 0.83-0.84 two, 0.82 three, 0.80-0.81 four (franky limits its
command to 0.8; 4 % of the packets skipped). The slip spreads over the packets after a
late one, not the command: a real arm on a realtime kernel has none."""


MAX_LATE_SHARE = 0.05
"""The most late ticks a check gives a verdict with. Measured on franky-sim in real time
on a host 2.5x slower than usual: 10 % of the ticks late read 0.97 j_max judged, 13-15 %
read 1.08-1.21 a_max (franky limits its command to 0.8 a_max; 1-3 % late on a quiet host
read 0.80). A real arm stops on such a link (libfranka's communication check)."""


def judged_packets(dq_d: np.ndarray, fresh: np.ndarray, settle: int = SETTLE_TICKS) -> np.ndarray:
    """The ticks (N,) whose command is judged against Franka's limits: each carries a
    new packet from franky, not within ``settle`` ticks after one that repeated the last
    packet (the client's was late: a loaded host, no realtime kernel; the change of the
    packets around it is the slip's). Ticks without a motion (NaN) stay: they separate
    the motions.
    """
    late = ~np.asarray(fresh, dtype=bool)
    disturbed = late.copy()
    for shift in range(1, settle + 1):
        disturbed[shift:] |= late[:-shift]
    return ~disturbed | np.isnan(dq_d).any(axis=1)


def tcp_tracking_error_mm(robot: Robot, q_ref: np.ndarray, q_meas: np.ndarray) -> np.ndarray:
    """|TCP(measured q) - TCP(reference q one tick earlier)| [mm] per tick."""
    data = mujoco.MjData(robot.model)

    def tcp(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        return data.site_xpos[robot.tcp_site_id].copy()

    return np.array(
        [
            1000 * np.linalg.norm(tcp(m) - tcp(r))
            for r, m in zip(q_ref[:-1], q_meas[1:], strict=True)
        ]
    )


def command_latency_ms(log, recording: Recording) -> float:
    """Time from the first non-zero command sent to the first sampled motion, on the
    simulator's clock [ms] (the send is placed on it through the system's monotonic clock,
    which both sides record): the same when the simulator runs slower than real time.
    """
    log_wall0 = float(log.meta["wall0_monotonic"])
    wall, sim_t, _, dq = recording.arrays()
    moving = np.flatnonzero(np.abs(log.arrays["qdot"][:, :7]).max(axis=1) > 1e-3)
    if not len(moving):
        return float("nan")
    t_cmd = log_wall0 + log.arrays["wall"][moving[0]]
    after = (wall >= t_cmd) & (np.abs(dq).max(axis=1) > 1e-3)
    if not after.any():
        return float("nan")
    return float(1000 * (sim_t[np.argmax(after)] - np.interp(t_cmd, wall, sim_t)))


@dataclass(frozen=True)
class CheckResult:
    """What one checked session did."""

    exit_code: int
    end_reason: str
    limits: LimitReport
    """franky's 1 kHz command (libfranka's dq_d) against Franka's limits, which are
    stated for the commanded signal: what a robot checks before it moves (the packets
    right after a late one skipped: :func:`judged_packets`)."""
    measured: LimitReport
    """franky-sim's arm (measured q, dq): where it went. Its accelerations are its servo's
    (a velocity loop on torque; joint 7's chatters at its 12 Nm limit), not ours."""
    tracking_rms_mm: float
    tracking_max_mm: float
    latency_ms: float
    ticks: int
    late_packets: int = 0
    """Simulator ticks that repeated franky's last packet (the next one was late)."""
    every_packet_acceleration_ratio: float = float("nan")
    """max |qddot| / a_max of franky's command with the packets after late ones included
    (``limits`` skips them: see ``SETTLE_TICKS``)."""
    realtime_share: float = float("nan")
    """The simulator's clock over the session as a share of wall time (1.0: real time)."""

    @property
    def late_share(self) -> float:
        """The share of the simulator's ticks whose packet from franky came late."""
        return self.late_packets / max(self.measured.samples, 1)

    @property
    def judgeable(self) -> bool:
        """Whether the host kept up (``MAX_LATE_SHARE``): the command's derivatives then
        measure the command, not the host's slips.
        """
        return self.late_share <= MAX_LATE_SHARE

    @property
    def session_ok(self) -> bool:
        """The session ended cleanly and the arm stayed inside the position and velocity
        limits (neither depends on the host's timing).
        """
        return (
            self.exit_code == 0
            and self.measured.position_margin >= 0.0
            and self.measured.velocity_margin >= 0.0
        )

    @property
    def ok(self) -> bool:
        """The session was clean (``session_ok``) and the command passed every limit."""
        return self.session_ok and self.limits.ok


def run_check(
    host: str = "127.0.0.1",
    extra_args: tuple[str, ...] = (),
    script: str = "robot_check",
    out: pathlib.Path | None = None,
    tracking_threshold: float = 0.05,
    lockstep: bool = True,
) -> CheckResult:
    """Run the scripted session on franky-sim and check what the simulator recorded.

    The session ticks on franky-sim's clock (about 88 % of real time here; slower on a
    host that cannot keep up, in ``lockstep``: see :class:`FrankySim`) with the app's
    tracking threshold for a real arm (0.05 rad, 0.1 s of lag allowed).
    """
    robot = load_robot("fr3")
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(out or tmp)
        with FrankySim(host, lockstep) as sim:
            time.sleep(0.2)
            wall0 = time.monotonic()
            # Its own process, as on a real arm (and no shared interpreter lock).
            code = subprocess.run(
                [
                    sys.executable, "-m", "teleop",
                    "--robot", "fr3", "--plant", "franky", "--host", host, "--no-realtime",
                    "--script", script, "--log", str(folder / "check"),
                    "--plot", str(folder / "check.png"),
                    "--tracking-threshold", str(tracking_threshold), *extra_args,
                ],
                capture_output=True,
                text=True,
                timeout=600,
            ).returncode  # fmt: skip
            time.sleep(0.3)  # the stop motion settles
        log = load_log(folder / "check.npz")
    wall, sim_t, q, dq = sim.recording.arrays()
    start = max(0, int(np.searchsorted(wall, wall0)))
    t, q, dq = sim_t[start:], q[start:], dq[start:]
    span = wall[-1] - wall[start] if len(t) > 1 else 0.0
    realtime_share = float((t[-1] - t[0]) / span) if span > 0 else float("nan")
    dq_d, fresh = sim.recording.commanded()
    dq_d, fresh = dq_d[start:], fresh[start:]
    judged = judged_packets(dq_d, fresh)
    limits = check_trajectory(robot, t[judged], q[judged], dq_d[judged], window=0.001)
    sent = judged_packets(dq_d, fresh, settle=0)
    every_packet = check_trajectory(robot, t[sent], q[sent], dq_d[sent], window=0.001)
    measured = check_trajectory(robot, t, q, dq)
    err = tcp_tracking_error_mm(robot, log.arrays["q"], log.arrays["q_plant"])
    return CheckResult(
        exit_code=code,
        end_reason=str(log.meta.get("end_reason")),
        limits=limits,
        measured=measured,
        tracking_rms_mm=float(np.sqrt(np.mean(err**2))) if len(err) else float("nan"),
        tracking_max_mm=float(err.max()) if len(err) else float("nan"),
        latency_ms=command_latency_ms(log, sim.recording),
        ticks=len(log),
        late_packets=int(np.count_nonzero(~sent)),
        every_packet_acceleration_ratio=every_packet.acceleration_ratio,
        realtime_share=realtime_share,
    )


def loopback_host(text: str) -> str:
    """``--host``: a loopback address (the check serves a simulated robot on it)."""
    try:
        loopback = text == "localhost" or ipaddress.ip_address(text).is_loopback
    except ValueError:
        loopback = False
    if not loopback:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a loopback address: the check serves its own simulated FR3 on "
            "127.0.0.0/8 or ::1 (a real arm: python -m teleop --plant franky --host ADDRESS)"
        )
    return text


def verdict(result: CheckResult) -> tuple[str, int]:
    """The report's last line and the exit code: PASS 0, FAIL 1, or no verdict 3 when the
    host missed too many of the simulator's ticks for the command's limits to mean
    anything (a session that failed, or an arm out of its limits, still fails).
    """
    if result.ok:
        return "PASS", 0
    if result.judgeable or not result.session_ok:
        return "FAIL", 1
    return (
        f"NO VERDICT: the host missed {result.late_share:.0%} of the simulator's ticks (over "
        f"{MAX_LATE_SHARE:.0%}), so the command's derivatives measure its slips: rerun with "
        "lockstep (without --realtime), or with less running beside it",
        3,
    )


def main(argv: list[str] | None = None) -> int:
    """Run the check and print the report; exit 1 if a limit was violated, 3 if the host
    was too slow to judge the command.
    """
    p = argparse.ArgumentParser(prog="python -m teleop.robot_check", description=__doc__)
    p.add_argument(
        "--host", type=loopback_host, default="127.0.0.1", help="loopback address for franky-sim"
    )
    p.add_argument("--controller", choices=["qp", "dls"], default="qp")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="tick at a real FR3's 1 kHz of wall time, without waiting for franky's packets "
        "(shows whether this host keeps up; a verdict needs under 5 %% of the ticks late)",
    )
    args = p.parse_args(argv)
    extra = () if args.controller == "qp" else (
        "--controller", "dls", "--allow-dls-on-robot", "--unsafe-no-limit-filter",
    )  # fmt: skip
    try:
        result = run_check(args.host, extra, lockstep=not args.realtime)
    except OSError as e:  # franky-sim could not serve there (its port taken, no such address)
        print(
            f"robot_check: error: cannot serve franky-sim at {args.host}: {e} (another check or "
            "franky-sim running? stop it, or pick another loopback address, e.g. 127.0.0.2)",
            file=sys.stderr,
        )
        return 2
    except TeleopIKError as e:  # no franky-sim, or one whose UDP socket it cannot reach
        print(f"robot_check: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the session stopped its arm and franky-sim was shut down
        print("robot_check: interrupted; no verdict", file=sys.stderr)
        return 130
    pace = "in real time" if args.realtime else "in lockstep"
    print(f"\nRobot check ({args.controller}) on franky-sim at {args.host}, {pace} (its clock at "
          f"{result.realtime_share:.0%} of real time): {result.ticks} ticks, "
          f"exit {result.exit_code}, ended: {result.end_reason}")  # fmt: skip
    print("  franky's 1 kHz command (dq_d), against Franka's limits:")
    for line in result.limits.lines():
        print(f"    {line}")
    print("  franky-sim's measured arm:")
    for line in result.measured.lines():
        print(f"    {line}")
    print(
        f"  TCP tracking error: RMS {result.tracking_rms_mm:.2f} mm, max {result.tracking_max_mm:.2f} mm"
    )
    print(f"  command-to-motion latency: {result.latency_ms:.1f} ms")
    print(
        f"  simulator ticks without a new packet from franky: {result.late_packets} "
        f"({result.late_share:.1%}; the "
        f"{SETTLE_TICKS} after each not judged; with them the command reads "
        f"{result.every_packet_acceleration_ratio:.3f} a_max: the host's timing slip)"
    )
    word, code = verdict(result)
    print(word)
    return code


if __name__ == "__main__":
    sys.exit(main())
