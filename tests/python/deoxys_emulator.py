#!/usr/bin/env python3
"""The franka-interface side of deoxys, for tests and emulated-hardware runs.

It speaks deoxys's wire protocol with the reference implementations: pyzmq (libzmq) for the
sockets and Google's protobuf runtime for the messages, compiled at start from
plugins/deoxys/proto/deoxys.proto by the reference compiler (grpcio-tools). It binds a PUB on
--pub-port and publishes FrankaRobotStateMessage at --state-hz; it connects a SUB to the
workstation's PUB (--workstation, --sub-port) and decodes every FrankaControlMessage.

Behaviour, as the real interface's:
- a controller starts only after a handshake: at least --handshake-min NO_CONTROL messages in
  a row before the first goal of a new controller type (a goal without one is rejected);
- OSC_POSE goals (absolute, or deltas on the current goal) are interpolated over
  traj_interpolator_time_fraction / --policy-rate-hz seconds (NO_OP, LINEAR_POSITION,
  LINEAR_POSE, MIN_JERK_POSE);
- when no message arrives within a goal's `timeout`, the controller stops and the arm holds;
- --reflex-after-s / --user-stop-after-s put the arm in Reflex (cartesian_reflex) or
  UserStopped that many seconds after the first accepted goal; --silent-after-s stops the
  state stream; a fault of the simulated arm (force limit) is a cartesian_reflex too.

The arm behind it (--plant): `lag` moves the end effector towards the interpolated goal with a
first-order lag (--lag-tau-s), with no contact; `sim` runs `sim-rig` (plugins/sim), the
simulator's arm, phantom and load cell in real time, whose load-cell reading it forwards to a
netft-emulator (--feed HOST:PORT) so that the F/T sensor measures the phantom's contact force.

Every decoded message and event is logged as a JSON line to --log, for the tests to check.
Prints `ready pub=P sub=S` once its sockets are up.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time

import zmq

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO_DIR = os.path.join(HERE, "..", "..", "plugins", "deoxys", "proto")


def load_messages():
    """Compiles deoxys.proto with the reference compiler and imports the generated module."""
    from grpc_tools import protoc
    import grpc_tools

    out = tempfile.mkdtemp(prefix="deoxys-pb-")
    include = os.path.join(os.path.dirname(grpc_tools.__file__), "_proto")
    rc = protoc.main(["protoc", f"-I{PROTO_DIR}", f"-I{include}", f"--python_out={out}",
                      os.path.join(PROTO_DIR, "deoxys.proto")])
    if rc != 0:
        sys.exit(f"deoxys-emulator: protoc failed ({rc})")
    sys.path.insert(0, out)
    import deoxys_pb2  # noqa: E402

    return deoxys_pb2


# Quaternions as (w, x, y, z).
def quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def quat_from_axis_angle(ax, ay, az):
    angle = math.sqrt(ax * ax + ay * ay + az * az)
    if angle < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    s = math.sin(angle / 2) / angle
    return (math.cos(angle / 2), ax * s, ay * s, az * s)


def slerp(a, b, s):
    dot = sum(x * y for x, y in zip(a, b))
    if dot < 0:
        b, dot = tuple(-x for x in b), -dot
    if dot > 0.9995:
        q = tuple(x + s * (y - x) for x, y in zip(a, b))
    else:
        th = math.acos(dot)
        wa, wb = math.sin((1 - s) * th) / math.sin(th), math.sin(s * th) / math.sin(th)
        q = tuple(wa * x + wb * y for x, y in zip(a, b))
    n = math.sqrt(sum(x * x for x in q))
    return tuple(x / n for x in q)


def column_major(p, q):
    """The 4x4 transform of pose (p, q), column-major, as libfranka's O_T_EE."""
    w, x, y, z = q
    r = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return [r[0][0], r[1][0], r[2][0], 0.0, r[0][1], r[1][1], r[2][1], 0.0,
            r[0][2], r[1][2], r[2][2], 0.0, p[0], p[1], p[2], 1.0]


class Goal:
    """A Cartesian goal and its stiffness."""

    def __init__(self, p, q, k):
        self.p, self.q, self.k = p, q, k


class Interpolation:
    """From one goal to the next over a duration, as the interface's trajectory interpolators."""

    def __init__(self, start, goal, kind, duration, now):
        self.start, self.goal, self.kind = start, goal, kind
        self.t0, self.duration = now, duration

    def at(self, now):
        s = 1.0 if self.duration <= 0 else min(1.0, (now - self.t0) / self.duration)
        if self.kind == "MIN_JERK_POSE":
            s = s ** 3 * (10 - 15 * s + 6 * s * s)
        elif self.kind == "NO_OP":
            s = 1.0
        p = tuple(a + s * (b - a) for a, b in zip(self.start.p, self.goal.p))
        q = self.goal.q if self.kind == "LINEAR_POSITION" else slerp(self.start.q, self.goal.q, s)
        return Goal(p, q, self.goal.k)


class LagPlant:
    """The end effector follows the goal with a first-order lag; no contact."""

    def __init__(self, p, q, tau):
        self.p, self.q, self.tau, self.t0 = p, q, tau, time.monotonic()
        self.goal, self.last = None, time.monotonic()

    def command(self, goal):
        self.goal = goal

    def state(self):
        now = time.monotonic()
        dt, self.last = now - self.last, now
        if self.goal is not None:
            a = 1.0 - math.exp(-dt / self.tau)
            self.p = tuple(x + a * (g - x) for x, g in zip(self.p, self.goal.p))
            self.q = slerp(self.q, self.goal.q, a)
        return now - self.t0, self.p, self.q, (0.0,) * 6, 0

    def close(self):
        pass


class SimPlant:
    """The simulator's arm, phantom and load cell, in a sim-rig process."""

    def __init__(self, args):
        cmd = [args.rig, "--config", args.rig_config, "--state-hz", str(args.state_hz)]
        if args.feed:
            cmd += ["--feed", args.feed]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     bufsize=1)
        self.latest = None
        self.ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        if not self.ready.wait(10):
            sys.exit("deoxys-emulator: sim-rig gave no state within 10 s")

    def _read(self):
        for line in self.proc.stdout:
            parts = line.split()
            if len(parts) == 16 and parts[0] == "S":
                v = [float(x) for x in parts[1:15]]
                self.latest = (v[0], tuple(v[1:4]), tuple(v[4:8]), tuple(v[8:14]), int(parts[15]))
                self.ready.set()

    def command(self, goal):
        line = "H\n" if goal is None else "G %r %r %r %r %r %r %r %r %r %r\n" % (
            *goal.p, *goal.q, *goal.k)
        try:
            self.proc.stdin.write(line)
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            sys.exit("deoxys-emulator: sim-rig is gone")

    def state(self):
        if self.proc.poll() is not None:
            sys.exit(f"deoxys-emulator: sim-rig exited ({self.proc.returncode})")
        return self.latest

    def close(self):
        self.proc.terminate()


class Emulator:
    """The interface's state machine: controller, handshake, goals, timeout, errors."""

    def __init__(self, args, pb, plant, log):
        self.args, self.pb, self.plant, self.log = args, pb, plant, log
        self.controller = None  # the running controller type's name
        self.last_type = None  # the last controller type that ran
        self.no_control_streak = 0
        self.interp = None
        self.deadline = None  # the running goal's timeout
        self.first_goal_at = None
        self.mode = "Idle"
        self.error = None  # the Errors field that is set
        self.frame = 0

    def record(self, **fields):
        if self.log:
            fields["t"] = time.monotonic()
            self.log.write(json.dumps(fields) + "\n")
            self.log.flush()

    def current_goal(self, now):
        if self.interp is not None:
            return self.interp.at(now)
        _, p, q, _, _ = self.plant.state()
        return Goal(p, q, [0.0, 0.0, 0.0])

    def handle(self, raw, now):
        pb = self.pb
        msg = pb.FrankaControlMessage.FromString(raw)
        kind = pb.FrankaControlMessage.ControllerType.Name(msg.controller_type)
        interp = pb.FrankaControlMessage.TrajInterpolatorType.Name(msg.traj_interpolator_type)
        entry = {"type": kind, "type_url": msg.control_msg.type_url, "timeout": msg.timeout,
                 "interpolator": interp, "fraction": msg.traj_interpolator_time_fraction,
                 "termination": msg.termination}
        if kind == "NO_CONTROL":
            dummy = pb.FrankaDummyControllerMessage()
            entry["unpacked"] = msg.control_msg.Unpack(dummy)
            self.no_control_streak += 1
            self.stop_controller(now, "no-control")
            self.record(**entry)
            return
        streak, self.no_control_streak = self.no_control_streak, 0
        if kind != "OSC_POSE":
            self.record(**entry, accepted=False, reason="unsupported controller")
            return
        osc = pb.FrankaOSCPoseControllerMessage()
        if not msg.control_msg.Unpack(osc):
            self.record(**entry, accepted=False, reason="control_msg is not an OSC pose message")
            return
        g = osc.goal
        entry.update(goal=[g.x, g.y, g.z, g.ax, g.ay, g.az], is_delta=g.is_delta,
                     k=list(osc.translational_stiffness), kr=list(osc.rotational_stiffness),
                     residual_mass=list(osc.config.residual_mass_vec))
        if self.error is not None:
            self.record(**entry, accepted=False, reason=f"robot in {self.mode}")
            return
        if self.last_type != kind and streak < self.args.handshake_min:
            self.record(**entry, accepted=False,
                        reason=f"controller switch after {streak} NO_CONTROL messages")
            return
        start = self.current_goal(now)
        q = quat_from_axis_angle(g.ax, g.ay, g.az)
        p = (g.x, g.y, g.z)
        if g.is_delta:
            p = tuple(a + b for a, b in zip(start.p, p))
            q = quat_mul(q, start.q)
        goal = Goal(p, q, list(osc.translational_stiffness))
        duration = msg.traj_interpolator_time_fraction / self.args.policy_rate_hz
        self.interp = Interpolation(start, goal, interp, duration, now)
        self.controller = self.last_type = kind
        self.deadline = now + msg.timeout
        self.mode = "Move"
        if self.first_goal_at is None:
            self.first_goal_at = now
        self.record(**entry, accepted=True)

    def stop_controller(self, now, why):
        if self.controller is not None:
            self.record(event="controller-stopped", why=why)
        self.controller, self.interp, self.deadline = None, None, None
        if self.error is None:
            self.mode = "Idle"

    def inject(self, now, fault):
        a = self.args
        since = None if self.first_goal_at is None else now - self.first_goal_at
        if self.error is None and since is not None:
            if a.reflex_after_s is not None and since >= a.reflex_after_s:
                self.error, self.mode = "cartesian_reflex", "Reflex"
            elif a.user_stop_after_s is not None and since >= a.user_stop_after_s:
                self.error, self.mode = "", "UserStopped"
        if self.error is None and fault:
            self.error, self.mode = "cartesian_reflex", "Reflex"
        if self.error is not None and self.controller is not None:
            self.record(event="error", mode=self.mode, error=self.error)
            self.stop_controller(now, self.mode)

    def state_message(self, now):
        t, p, q, wrench, fault = self.plant.state()
        self.inject(now, fault)
        pb = self.pb
        s = pb.FrankaRobotStateMessage()
        s.O_T_EE.extend(column_major(p, q))
        s.q.extend([0.0] * 7)
        s.dq.extend([0.0] * 7)
        s.O_F_ext_hat_K.extend(wrench)
        s.K_F_ext_hat_K.extend(wrench)
        if self.error:
            setattr(s.current_errors, self.error, True)
            setattr(s.last_motion_errors, self.error, True)
        s.control_command_success_rate = 1.0
        s.robot_mode = pb.FrankaRobotStateMessage.RobotMode.Value(self.mode)
        s.time.toSec = t
        s.time.toMSec = int(t * 1000)
        self.frame += 1
        s.frame = self.frame
        return s.SerializeToString()

    def tick(self, now):
        if self.deadline is not None and now > self.deadline:
            self.stop_controller(now, "timeout")
        self.plant.command(None if self.interp is None else self.interp.at(now))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pub-port", type=int, default=5556, help="the interface's PUB_PORT")
    ap.add_argument("--sub-port", type=int, default=5555, help="the interface's SUB_PORT")
    ap.add_argument("--workstation", default="127.0.0.1", help="the workstation's address")
    ap.add_argument("--state-hz", type=float, default=500.0)
    ap.add_argument("--policy-rate-hz", type=float, default=80.0, help="CONTROL.POLICY_RATE")
    ap.add_argument("--handshake-min", type=int, default=10)
    ap.add_argument("--plant", choices=["lag", "sim"], default="lag")
    ap.add_argument("--lag-tau-s", type=float, default=0.02)
    ap.add_argument("--initial-position", default="0.5,0.0,0.05")
    ap.add_argument("--rig", help="the sim-rig program (--plant sim)")
    ap.add_argument("--rig-config", help="the experiment file sim-rig builds the bench from")
    ap.add_argument("--feed", help="netft-emulator's feed address, HOST:PORT (--plant sim)")
    ap.add_argument("--reflex-after-s", type=float)
    ap.add_argument("--user-stop-after-s", type=float)
    ap.add_argument("--silent-after-s", type=float)
    ap.add_argument("--exit-after-s", type=float)
    ap.add_argument("--log", help="a JSON-lines file of every decoded message and event")
    args = ap.parse_args()

    pb = load_messages()
    ctx = zmq.Context()
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(f"tcp://127.0.0.1:{args.pub_port}")
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(f"tcp://{args.workstation}:{args.sub_port}")
    if args.plant == "sim":
        plant = SimPlant(args)
    else:
        p = tuple(float(x) for x in args.initial_position.split(","))
        plant = LagPlant(p, (0.0, 1.0, 0.0, 0.0), args.lag_tau_s)
    log = open(args.log, "a") if args.log else None
    emu = Emulator(args, pb, plant, log)
    print(f"ready pub={args.pub_port} sub={args.sub_port}", flush=True)

    start = time.monotonic()
    period = 1.0 / args.state_hz
    next_t = start
    try:
        while True:
            now = time.monotonic()
            if args.exit_after_s is not None and now - start >= args.exit_after_s:
                break
            while True:
                try:
                    raw = sub.recv(zmq.NOBLOCK)
                except zmq.Again:
                    break
                emu.handle(raw, now)
            emu.tick(now)
            silent = args.silent_after_s is not None and now - start >= args.silent_after_s
            if not silent:
                pub.send(emu.state_message(now))
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_t = time.monotonic()
    except KeyboardInterrupt:
        pass
    finally:
        plant.close()
        pub.close()
        sub.close()
        ctx.term()


if __name__ == "__main__":
    main()
