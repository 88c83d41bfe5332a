"""Plant node: the MuJoCo OMAV (or, with vehicle.type fasthex, the FAST-Hex: sim/fasthex.py) with its Pixhawk (IMU,
actuators) and Vicon, owner of /clock.

    python -m tiltrotor_ros.nodes.plant [--ros-args --params-file F ... -p sim.seed:=3]

Publishes (each control tick, sensors at their own rates): /clock, /pixhawk/imu, /vicon/omav/pose,
/pixhawk/actuator_state, /sim/ground_truth (nav_msgs/Odometry: pose in world, twist in the body frame
as nav_msgs defines), /sim/ground_truth_acceleration, /sim/imu_bias (true biases, sensor_msgs/Imu
fields), /sim/power (PowerState: the motors' electrical power and energy, the battery's state),
/sim/plant_status; /sim/failsafe (FailsafeEvent) when the failsafe changes (sim/failsafe.py: a
controlled descent after sim.command_timeout, outside the geofence or at the battery's cut-off, latched;
"landed" on the floor); /sim/scenario (ScenarioEvent) with sim.scenario: the scenario at the first tick, then
each event's onset and end as they happen (sim/scenario.py). Subscribes /pixhawk/actuator_command.

Lockstep (sim.lockstep true): publish tick k's messages, wait for the command stamped t_k, advance.
The first tick waits for a command publisher and sim.lockstep_min_subscribers IMU subscribers. With the
start-up handshake (graph.await_ready, as every tool of this project starts a graph) every endpoint is
matched before the first tick and delivery is reliable: each tick is published once, so no subscriber
and no bag sees a sample twice, whatever the load. Without it (nodes started by hand) a message can be
lost while the nodes still discover each other, so a tick without an answer after
sim.lockstep_resend_after is published again (the nodes answer a tick seen again with their first
answer). After each sim.lockstep_wall_timeout without the command the plant logs which topic it is
waiting for (and keeps waiting; the supervisor ends a stalled graph). Real time: when a commander is there,
the first tick is published and its command awaited (at most sim.lockstep_wall_timeout) before the wall
clock starts; from then each tick is paced to the wall clock: it goes out in its slot, and as soon as its
command has come the physics is stepped to the next tick, which then waits for its own slot (so the slot is
not spent on the physics); a tick without a command by the next slot is stepped with the newest command there
is. Commands for earlier ticks count as late, ticks without a new command as missing, and the plant's failsafe
takes over after sim.command_timeout. Each /pixhawk/actuator_state says which command was flown over the tick that led
to it (command_stamp, command_flown), so that the allocator judges the actuators against that one.
In both modes the first tick also waits for the start-up handshake (nodes/handshake.py ReadyGate): the
/graph/ready announcements of graph.await_ready, and the plant's own publishers matched by the nodes of
graph.await_readers.

At the end (sim.duration, a fault, or SIGINT / SIGTERM, which end the loop within one spin) the plant
publishes its final /sim/plant_status and waits until every subscriber acknowledged its last messages
(at most 2 s; params/fastdds.xml), so that the bag and the supervisor get them.

Lockstep ticks answered later than sim.lockstep_deadline (wall s from the tick's publication to its command)
for sim.lockstep_deadline_ticks ticks in a row end the run: a node that answers, but far too slowly to fly.

Exit codes: 0 run ended (sim.duration reached, SIGINT/SIGTERM), 2 bad parameters, 3 simulation fault,
5 answers too late (sim.lockstep_deadline).
"""

from __future__ import annotations

import json
import signal
import sys
import time
from functools import partial

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import String

from tiltrotor_msgs.msg import (AccelerationEstimate, ActuatorState, FailsafeEvent, PlantStatus, LockstepTick,
                                PowerState, ScenarioEvent)
from tiltrotor_ros.bagio import wire
from tiltrotor_ros.core import so3
from tiltrotor_ros.runtime.errors import EXIT_LATE
from tiltrotor_ros.nodes.base import FramePackers, declare_params, load_params, make_executor, run_node, take
from tiltrotor_ros.nodes.handshake import ReadyGate, names
from tiltrotor_ros.nodes.topics import READY_QOS, READY_TOPIC, RELIABLE, TOPICS
from tiltrotor_ros.sim import make_plant
from tiltrotor_ros.sim.plant import PlantFault

NAME = "plant"
WORLD, BODY = "world", "base_link"


class LateAnswers(RuntimeError):
    """Lockstep: sim.lockstep_deadline_ticks ticks in a row were answered after sim.lockstep_deadline."""


class PlantNode(Node):
    """The world side's plant node (module docstring): it steps the simulated vehicle (``plant_class``) one
    control tick at a time, in lockstep with /pixhawk/actuator_command or paced to the wall clock, after the
    start-up handshake. Each tick it publishes /clock, /pixhawk/imu, /vicon/omav/pose, /pixhawk/actuator_state,
    /sim/ground_truth, /sim/ground_truth_acceleration, /sim/imu_bias, /sim/power (and /sim/lockstep in
    lockstep); /sim/plant_status every 10th tick and at the end, /sim/failsafe and /sim/scenario as they happen.
    :meth:`run` is the loop."""

    #: what is simulated (stand_ins/trivial.py puts a plant without physics here, for the messaging floor)
    #: what makes the plant of the parameters (sim/__init__.py make_plant: the OMAV's or the FAST-Hex's)
    plant_class = staticmethod(make_plant)
    #: SIGINT / SIGTERM end the loop (rclpy installs no handlers: run_nodes), so that the final status is
    #: published and delivered before the process exits
    handles_signals = True

    def __init__(self, argv):
        super().__init__(NAME, parameter_overrides=[Parameter("use_sim_time", value=False)])
        params = declare_params(self, load_params(NAME, argv), ("vehicle", "sim", "graph"))
        self.params = params
        self.plant = self.plant_class(params)
        self.lockstep = params["sim.lockstep"]
        self.resend_after = params["sim.lockstep_resend_after"]
        self.duration_ns = int(round(params["sim.duration"] * 1e9))
        self.wall_timeout = params["sim.lockstep_wall_timeout"]
        self.deadline = params["sim.lockstep_deadline"]
        self.deadline_ticks = params["sim.lockstep_deadline_ticks"]
        self._past_deadline = 0                # lockstep: ticks in a row answered after sim.lockstep_deadline
        self.min_subs = params["sim.lockstep_min_subscribers"]
        sd = lambda k: (params[f"sim.imu.{k}"] * np.sqrt(params["sim.imu_rate"])) ** 2  # noqa: E731
        self._acc_var, self._gyr_var = sd("accel_noise_density"), sd("gyro_noise_density")
        pub = lambda t, name: self.create_publisher(t, TOPICS[name], RELIABLE)  # noqa: E731
        self.pub_clock = pub(Clock, "clock")
        self.pub_imu = pub(Imu, "imu")
        self.pub_mocap = pub(PoseStamped, "mocap")
        self.pub_state = pub(ActuatorState, "actuator_state")
        self.pub_truth = pub(Odometry, "ground_truth")
        self.pub_truth_acc = pub(AccelerationEstimate, "ground_truth_accel")
        self.pub_bias = pub(Imu, "imu_bias")
        self.pub_power = pub(PowerState, "power")
        self.pub_status = pub(PlantStatus, "plant_status")
        self.pub_failsafe = pub(FailsafeEvent, "failsafe")
        self.pub_scenario = pub(ScenarioEvent, "scenario")
        self.pub_lockstep = pub(LockstepTick, "lockstep")
        self._events_sent = self._scenario_sent = 0
        take(self, TOPICS["actuator_command"], self._on_command, RELIABLE)
        self._set_up_packers()
        # start-up handshake: this node's publishers matched by graph.await_readers, and the announcements
        # of graph.await_ready heard (ReadyGate)
        self.gate = ReadyGate(self, params["graph.await_readers"], announce=False)
        self.await_ready = set(names(params["graph.await_ready"]))
        self.heard_ready: set[str] = set()
        self.create_subscription(String, READY_TOPIC, lambda m: self.heard_ready.add(m.data), READY_QOS)
        self.executor_ = make_executor(self.context)
        self.executor_.add_node(self)
        self._latest = None          # newest command message (real time) or the one for this tick
        self._flown: int | None = None  # stamp of the command flown since the last tick (ActuatorState)
        self._answered = False
        self.late = self.missing = self.resent = 0
        self._lags: list[float] = []          # real time: wall seconds each tick was published after its slot
        self._logged = (0, 0)                  # (late, missing) already said in the log
        self._wall0 = None
        self.fault: str | None = None
        self.stop_signal: int | None = None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _set_up_packers(self) -> None:
        """Every per-tick message as a prototype's CDR bytes with the tick's numbers written in (wire.Packer)."""
        var = np.zeros(9)
        imu_cov = dict(orientation_covariance=np.array([-1.0, *[0.0] * 8]))     # no orientation estimate
        self._pack_clock = wire.codec("rosgraph_msgs/msg/Clock").packer("clock").pack
        self._pack_mocap = FramePackers("geometry_msgs/msg/PoseStamped", "header.stamp", "pose.position",
                                        "pose.orientation")[WORLD]
        var[0::4] = self._gyr_var
        gyr = var.copy()
        var[0::4] = self._acc_var
        self._pack_imu = FramePackers("sensor_msgs/msg/Imu", "header.stamp", "angular_velocity", "linear_acceleration",
                                      angular_velocity_covariance=gyr, linear_acceleration_covariance=var,
                                      **imu_cov)[BODY]
        self._pack_state = FramePackers("tiltrotor_msgs/msg/ActuatorState", "header.stamp", "rotor_speed",
                                        "tilt_angle", "tilt_rate", "command_stamp", "command_flown")[BODY]
        self._pack_truth = FramePackers("nav_msgs/msg/Odometry", "header.stamp", "pose.pose.position",
                                        "pose.pose.orientation", "twist.twist.linear", "twist.twist.angular",
                                        child_frame_id=BODY)[WORLD]
        self._pack_truth_acc = FramePackers("tiltrotor_msgs/msg/AccelerationEstimate", "header.stamp", "linear",
                                            "angular")[WORLD]
        self._pack_bias = FramePackers("sensor_msgs/msg/Imu", "header.stamp", "linear_acceleration",
                                       "angular_velocity", **imu_cov)[BODY]
        self._pack_power = FramePackers("tiltrotor_msgs/msg/PowerState", "header.stamp", "rotor_power", "power",
                                        "rotor_energy", "energy", "voltage", "current", "state_of_charge",
                                        "speed_limit")[BODY]
        self._tick_codec = wire.codec("tiltrotor_msgs/msg/LockstepTick")
        self._header = wire.codec("std_msgs/msg/Header").view
        self._status = wire.codec("tiltrotor_msgs/msg/PlantStatus")
        self._failsafe_event = wire.codec("tiltrotor_msgs/msg/FailsafeEvent")
        self._scenario_event = wire.codec("tiltrotor_msgs/msg/ScenarioEvent")

    # ------------------------------------------------------------------ input
    def _on_command(self, msg):
        """A tiltrotor_msgs/ActuatorCommand (wire view)."""
        stamp = msg.header.stamp
        now = self.plant.stamp_ns
        if self.lockstep:
            if stamp == now:
                self._latest, self._answered = msg, True
            elif stamp < now:
                self.late += 1
            return
        if stamp < now - self.plant.tick_ns:
            self.late += 1
        self._latest = msg

    def _answered_now(self, prev) -> bool:
        """Real time: whether the command of the current tick came (a new one, not a late one of an earlier
        tick: that does not end the tick's wait)."""
        m = self._latest
        return m is not prev and m.header.stamp >= self.plant.stamp_ns

    def _apply(self, msg) -> None:
        if self.plant.set_command(msg.rotor_speed, msg.tilt_angle):
            self._flown = msg.header.stamp        # (a rejected command leaves the last valid one flying)
        else:
            self.get_logger().warn(f"actuator command rejected ({self.plant.counters.commands_rejected} so far): "
                                   f"{self.plant.counters.last_reject_reason}; holding the last valid command",
                                   throttle_duration_sec=1.0)

    # ------------------------------------------------------------------ output
    def _publish(self, o) -> None:
        stamp = o.stamp_ns
        self.pub_clock.publish(self._pack_clock(stamp))
        if self.lockstep:                   # the tick's manifest: which poses to wait for (LockstepTick.msg)
            self.pub_lockstep.publish(self._tick_codec.encode(
                (self._header(stamp, WORLD), [s.stamp_ns for s in o.mocap])))
        for s in o.mocap:
            self.pub_mocap.publish(self._pack_mocap(s.stamp_ns, s.position, s.quat_xyzw))
        for s in o.imu:
            self.pub_imu.publish(self._pack_imu(s.stamp_ns, s.gyro, s.accel))
        # the NUC's inputs of the tick are out: its nodes work on them (another core) while this process builds
        # and sends the evaluation topics, which no NUC node waits for (the controller on ground truth does:
        # it waits for those too, and every node waits for all inputs of its tick, in whatever order they come)
        # and which command was flown over the tick that led here (none: the failsafe's own, or none yet)
        flown = self._flown is not None and self.plant.failsafe not in ("descend", "landed")
        self.pub_state.publish(self._pack_state(stamp, o.rotor_speed, o.tilt_angle, o.tilt_rate,
                                                self._flown if flown else 0, flown))
        self.pub_truth.publish(self._pack_truth(stamp, o.position, o.quat_xyzw,
                                                so3.matrix_xyzw(o.quat_xyzw).T @ o.velocity,      # body frame
                                                o.angular_velocity))
        self.pub_truth_acc.publish(self._pack_truth_acc(stamp, o.acceleration, o.angular_acceleration))
        self.pub_bias.publish(self._pack_bias(stamp, o.accel_bias, o.gyro_bias))
        e = o.power
        self.pub_power.publish(self._pack_power(stamp, e.rotor_power, e.power, e.rotor_energy, e.energy, e.voltage,
                                                e.current, e.soc, e.speed_cap))

    def publish_status(self) -> None:
        """Publish /sim/plant_status (real-time factor, tick lags in s, command and tick counters, mode, failsafe
        state); in real time also warn, at most once a second, when more commands were late or missing."""
        c = self.plant.counters
        wall = time.monotonic() - self._wall0 if self._wall0 else 0.0
        p50 = p99 = lag_max = 0.0
        if self._lags:
            p50, p99 = (float(x) for x in np.percentile(self._lags, [50, 99]))
            lag_max = max(self._lags)
        s = self._status.view(
            self._header(self.plant.stamp_ns, WORLD), self.plant.t / wall if wall > 0 else 0.0, p50, p99, lag_max,
            c.commands_accepted, c.commands_rejected, c.commands_overridden, self.late, self.missing, self.resent,
            PlantStatus.MODE_LOCKSTEP if self.lockstep else PlantStatus.MODE_REALTIME, self.plant.failsafe,
            c.last_reject_reason)
        self.pub_status.publish(self._status.encode(s))
        if (self.late, self.missing) != self._logged and not self.lockstep:
            # said while it happens (at most once a second), not only at the end
            self.get_logger().warn(f"real time: {self.late} command(s) late and {self.missing} tick(s) without a new "
                                   f"command so far, at t = {self.plant.t:.2f} s (ticks up to "
                                   f"{lag_max * 1e3:.1f} ms behind the wall clock)", throttle_duration_sec=1.0)
            self._logged = (self.late, self.missing)

    # ------------------------------------------------------------------ loop
    def _on_signal(self, signum, frame):
        self.stop_signal = signum            # the loop ends within one spin (run_nodes: handles_signals)

    def _running(self) -> bool:
        return self.stop_signal is None and rclpy.ok(context=self.context)

    def _spin_until(self, predicate, deadline) -> bool:
        while self._running():
            if predicate():
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return predicate()
            self.executor_.spin_once(timeout_sec=min(left, 0.05))
        return False

    def _waiting_for(self) -> list[str]:
        """What the first tick still waits for (empty: start)."""
        out = []
        if self.lockstep:
            topic, imu = TOPICS["actuator_command"], TOPICS["imu"]
            if self.count_publishers(topic) < 1:
                out.append(f"no publisher on {topic}: start the allocator (or a commander) or set sim.lockstep false")
            if self.count_subscribers(imu) < self.min_subs:
                out.append(f"{self.count_subscribers(imu)} subscriber(s) on {imu}, need {self.min_subs} "
                           "(sim.lockstep_min_subscribers)")
        missing = sorted(self.await_ready - self.heard_ready)
        if missing:
            out.append(f"no {READY_TOPIC} announcement yet from {', '.join(missing)} (graph.await_ready)")
        if not self.gate.check():
            out += self.gate.pending()
        return out

    def _wait_for_peers(self) -> None:
        while not self._spin_until(lambda: not self._waiting_for(), time.monotonic() + self.wall_timeout):
            if not self._running():
                return
            self.get_logger().warn("waiting to start: " + "; ".join(self._waiting_for()))

    def _first_tick_answered(self, o) -> bool:
        """Real time, before the wall clock starts: publish the first tick and wait (at most
        sim.lockstep_wall_timeout) for its command, when a commander is there to answer it; whether it came."""
        if self.count_publishers(TOPICS["actuator_command"]) < 1:
            return False                    # nothing commands this plant: real time at once (its failsafe flies)
        self._publish(o)
        if self._spin_until(lambda: self._latest is not None and self._latest.header.stamp == o.stamp_ns,
                            time.monotonic() + self.wall_timeout):
            return True
        if self._running():
            self.get_logger().warn(f"real time: no answer to the first tick within {self.wall_timeout:g} s "
                                   "(sim.lockstep_wall_timeout); starting without it")
        return False

    def _lockstep_tick(self, o) -> bool:
        """Publish tick o, wait for its command (without the handshake: publish it again after
        sim.lockstep_resend_after); False when shut down."""
        self._answered = False
        self._publish(o)
        t_start = time.monotonic()
        wait = self.wall_timeout if self.await_ready else min(self.resend_after, self.wall_timeout)
        warned = t_start
        while not self._spin_until(lambda: self._answered, time.monotonic() + wait):
            if not self._running():
                return False
            if not self.await_ready:
                self.resent += 1
                self._publish(o)
            if time.monotonic() - warned < self.wall_timeout:
                continue
            warned = time.monotonic()
            self.get_logger().warn(
                f"lockstep: waiting {time.monotonic() - t_start:.0f} s for {TOPICS['actuator_command']} stamped "
                f"t = {o.t:.3f} s ({self.count_publishers(TOPICS['actuator_command'])} publisher(s)); the sim is "
                "paused")
        waited = time.monotonic() - t_start
        if self.deadline and waited > self.deadline:
            self._past_deadline += 1
            if self._past_deadline >= self.deadline_ticks:
                raise LateAnswers(f"lockstep: the last {self._past_deadline} ticks were each answered later than "
                                  f"sim.lockstep_deadline = {self.deadline:g} s (the last after {waited:.2f} s)")
        else:
            self._past_deadline = 0
        self._apply(self._latest)
        return True

    def _flush(self, timeout=2.0) -> None:
        """Wait (up to ``timeout`` s in all) until every subscriber acknowledged what this plant published.
        A reader that was behind (its queue full under load) gets the messages it missed again only while
        their writer lives: without this wait the last ones (the final /sim/plant_status) could be lost to
        the recorder and the supervisor. The acknowledgements answer the writers' heartbeats (every 50 ms:
        params/fastdds.xml)."""
        end = time.monotonic() + timeout
        for pub in (self.pub_status, self.pub_failsafe, self.pub_scenario, self.pub_lockstep, self.pub_truth,
                    self.pub_state, self.pub_clock, self.pub_imu, self.pub_mocap, self.pub_truth_acc, self.pub_bias,
                    self.pub_power):
            left = end - time.monotonic()
            if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                self.get_logger().warn(f"{pub.topic_name}: not every subscriber acknowledged the last messages "
                                       f"within {timeout:g} s")
                return

    def _publish_failsafe_events(self) -> None:
        """Publish and log the failsafe changes since the last call (sim/plant.py FailsafeEvent)."""
        for e in self.plant.failsafe_events[self._events_sent:]:
            self.pub_failsafe.publish(self._failsafe_event.encode(self._failsafe_event.view(
                self._header(e.stamp_ns, WORLD), e.position, e.velocity, float(e.mechanical_energy), e.state,
                e.cause)))
            where = ", ".join(f"{x:.2f}" for x in e.position)
            if e.state == "descend":
                self.get_logger().error(
                    f"FAILSAFE at t = {e.t:.3f} s ({e.cause}) at [{where}] m: controlled descent for the rest of "
                    f"the run, commands no longer flown (sim/failsafe.py)")
            else:
                self.get_logger().warn(f"failsafe: landed at t = {e.t:.3f} s at [{where}] m, rotors stopped")
        self._events_sent = len(self.plant.failsafe_events)

    def _publish_scenario(self, loaded=False) -> None:
        """The scenario itself (``loaded``, at the first tick), then its events since the last call, each
        published and logged as it happens (sim/plant.py ScenarioRecord)."""
        sc = self.plant.scenario
        if sc is None:
            return
        event = self._scenario_event
        if loaded:
            self.pub_scenario.publish(event.encode(event.view(self._header(0, WORLD), -1, "loaded", "scenario",
                                                              json.dumps(sc.describe()))))
            self.get_logger().info(f"scenario {sc.name} ({sc.source}): {len(sc.events)} event(s)")
        for r in self.plant.scenario_log[self._scenario_sent:]:
            self.pub_scenario.publish(event.encode(event.view(self._header(r.stamp_ns, WORLD), r.index, r.phase,
                                                              r.kind, json.dumps(r.detail))))
            self.get_logger().warn(f"scenario: t = {r.t:.3f} s: {r.kind} {r.phase} (event {r.index}: {r.detail})")
        self._scenario_sent = len(self.plant.scenario_log)

    def run(self) -> int:
        """Wait until the first tick can go (the start-up handshake; in lockstep a commander and the IMU
        subscribers), then fly until sim.duration (0: until stopped), a signal, a simulation fault or answers too
        late; publish the final status and wait for it to be delivered. Returns the exit code: 0 ended,
        3 simulation fault, EXIT_LATE (5) answers too late."""
        mode = "lockstep" if self.lockstep else "real time"
        which = "FAST-Hex" if self.params["vehicle.type"] == "fasthex" else "OMAV"
        self.get_logger().info(f"{which} plant: {mode}, physics {self.params['sim.physics_rate']:g} Hz, control "
                               f"{self.params['sim.control_rate']:g} Hz, seed {self.params['sim.seed']}, "
                               f"duration {self.params['sim.duration']:g} s (0 = until stopped)")
        self._wait_for_peers()
        self._publish_scenario(loaded=True)
        o = self.plant.observe()
        self._wall0 = time.monotonic()
        tick = self.plant.tick_ns * 1e-9
        k = 0
        try:
            # real time starts once the first tick was answered (a NUC still warming up would otherwise miss the
            # first ticks' deadlines): its command is flown, and the wall clock counts from here, tick 1 due now
            answered = not self.lockstep and self._first_tick_answered(o)
            if answered:
                self._wall0 = time.monotonic() - tick
            while self._running():
                if self.lockstep:
                    if not self._lockstep_tick(o):
                        break
                elif answered and k == 0:
                    self._apply(self._latest)
                else:
                    # the tick goes out in its slot; its physics was stepped before it (below), as soon as the
                    # command came, so the slot is not spent on it
                    slot = self._wall0 + k * tick
                    self._spin_until(lambda: False, slot)
                    self._lags.append(max(0.0, time.monotonic() - slot))
                    self._publish(o)
                    prev = self._latest
                    self._spin_until(partial(self._answered_now, prev), slot + tick)
                    self.executor_.spin_once(timeout_sec=0)   # even when behind schedule, read what came
                    if self._latest is not None and self._latest is not prev:
                        self._apply(self._latest)
                    else:
                        self.missing += 1
                if self.duration_ns and self.plant.stamp_ns >= self.duration_ns:
                    break
                o = self.plant.advance()
                if len(self.plant.failsafe_events) > self._events_sent:
                    self._publish_failsafe_events()
                if len(self.plant.scenario_log) > self._scenario_sent:
                    self._publish_scenario()
                k += 1
                if k % 10 == 0:
                    self.publish_status()
        except LateAnswers as exc:
            self.get_logger().error(f"{exc}; stopping the plant (exit {EXIT_LATE})")
            self.publish_status()
            self._flush()
            return EXIT_LATE
        except PlantFault as exc:
            self.fault = str(exc)
            self.get_logger().error(f"{exc}; stopping the plant (exit 3)")
            self.publish_status()
            self._flush()
            return 3
        except Exception:
            # the context shut down between a check and a publish: an interrupted run, not a failure
            # (anything else is re-raised)
            if rclpy.ok(context=self.context):
                raise
        if self.stop_signal is not None:
            # a signal ended the run: its last status (what was flown until now) still reaches the bag
            print(f"[plant] {signal.Signals(self.stop_signal).name}: interrupted at t = {self.plant.t:.3f} s",
                  file=sys.stderr, flush=True)
            self.publish_status()
            self._flush(1.0)
            return 0
        if not rclpy.ok(context=self.context):
            return 0
        self.publish_status()
        self._flush()
        c = self.plant.counters
        self.get_logger().info(f"plant done at t = {self.plant.t:.3f} s: {c.commands_accepted} commands, "
                               f"{c.commands_rejected} rejected, {c.commands_overridden} overridden by the failsafe, "
                               f"{self.late} late, {self.missing} missing, {self.resent} resent, failsafe "
                               f"{self.plant.failsafe}")
        return 0


def main(argv=None) -> int:
    """Run the plant node as a process of its own; returns the exit code."""
    return run_node(NAME, PlantNode, argv)


if __name__ == "__main__":
    sys.exit(main())
