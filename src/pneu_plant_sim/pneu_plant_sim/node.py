"""``plant_sim``: the simulated pneumatic axis as a ROS 2 node (a thin shell over the core).

Publishes ``state`` (pneu_msgs/ActuatorState) and takes ``valve_command``
(pneu_msgs/ValveCommand). Two clock modes:

* ``realtime``: a wall-clock timer advances the plant one control period per tick with the
  last valid command and publishes the new state stamped with the node's clock.
* ``lockstep``: the node is the clock source. It publishes ``/clock`` and the state at t_k,
  waits for the command computed from that state (matched by stamp), applies it over
  [t_k, t_k + dt) and goes on: as fast as the controller answers, deterministically, however
  busy the machine. The loop counts as closed from the first command that answers the current
  state. Until then, and whenever nobody publishes on ``valve_command`` any more, the sim runs
  at real-time pace with the last command (the watchdog closes the valve), so it never hangs.
  A connected commander that does not answer within ``lockstep_timeout_s`` (wall) is a fault:
  counted, logged, and the sim falls back to real-time pace until a command answers the current
  state again. Every state reached without its command carries ``STATUS_UNCOMMANDED``; an
  episode that contains one is not deterministic and is reported invalid
  (:mod:`ca_tuner.episode_node`).

Watchdog (the driver contract, see README): no valid command for ``watchdog_s`` of the sim's
clock closes the valve (0 V); a NaN/inf or out-of-range command is refused and closes the
valve at once. Both are reported in ``state.status`` and a throttled warning.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from pneu_msgs.msg import ActuatorState, ValveCommand
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from pneu_util.lifecycle import quiet_after_shutdown, run_nodes
from pneu_util.stamps import stamp_msg, stamp_ns
from std_srvs.srv import Trigger

from .errors import PlantError
from .integrate import Disturbance, PlantStepper, SensorModel
from .model import P1, P2, V, X, XV, initial_state
from .params import _UNITS, FIELD_NAMES, PARAM_RANGES, PlantParams

#: node parameters other than the plant's: name -> (default, (min, max) or None, description)
NODE_PARAMS: dict[str, tuple[Any, tuple[float, float] | None, str]] = {
    'rate_hz': (1000.0, (1.0, 20000.0), 'control / publish rate [Hz]'),
    'clock_mode': ('realtime', None, "'realtime' (wall timer) or 'lockstep' (publishes /clock)"),
    'lockstep_timeout_s': (2.0, (1e-3, 60.0),
                           'lockstep: wall time to wait for the command of a state while a '
                           'commander is connected; past it the sim advances without it (a '
                           'fault: STATUS_UNCOMMANDED, counted, logged) [s]'),
    'watchdog_s': (0.02, (1e-4, 10.0), 'no valid command for this sim time closes the valve [s]'),
    'initial_position': (0.0, (-0.25, 0.25), 'initial and reset position from mid-stroke [m]'),
    'disturbance_time_s': (0.0, (0.0, 1e6), 'disturbance step time, sim clock since start [s]'),
    'disturbance_force_n': (0.0, (-1e4, 1e4), 'disturbance force, opposes extension [N]'),
    'noise_seed': (0, (0, 2**31 - 1), 'seed of the sensor noise'),
    'frame_id': ('axis', None, 'frame_id of the published states'),
    'latency_report_period_s': (0.0, (0.0, 3600.0),
                                'real time: log command latency (arrival - stamp of the state '
                                'it answers) p50/p99/max and unanswered ticks every this many '
                                'seconds (0: off) [s]'),
    'lockstep_max_rtf': (0.0, (0.0, 1000.0),
                         'lockstep: run at most this many times faster than real time, so '
                         'that slower subscribers (a recorder) keep up (0: as fast as the '
                         'controller answers) [-]'),
    'clock_period_s': (0.01, (0.0, 1.0),
                       'lockstep: publish /clock at most this often in sim time [s] (0: every '
                       'step); stamps stay exact, only sim-time timers and clocks get coarser'),
}
SENSOR_FIELDS = tuple(SensorModel.__dataclass_fields__)
CLOCK_MODES = ('realtime', 'lockstep')
#: lockstep: wall period of the timer that times out a silent commander and free-runs [s]
LOCKSTEP_TICK_S = 0.005
#: lockstep free run: at most this many steps per timer tick, then the pace is re-anchored
FREE_RUN_BURST = 20


def _descriptor(description: str, rng: tuple[float, float] | None, integer: bool = False
                ) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=description)
    if rng is not None and not integer:
        desc.floating_point_range = [FloatingPointRange(from_value=float(rng[0]),
                                                        to_value=float(rng[1]), step=0.0)]
    return desc


class PlantSimNode(Node):
    """ROS shell of :class:`~pneu_plant_sim.integrate.PlantStepper`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('plant_sim', **kwargs)
        for name, (default, rng, text) in NODE_PARAMS.items():
            self.declare_parameter(name, default, _descriptor(text, rng, isinstance(default, int)))
        nominal = PlantParams.nominal()
        for name in FIELD_NAMES:
            self.declare_parameter(
                f'plant.{name}', float(getattr(nominal, name)),
                _descriptor(f'plant parameter {name} [{_UNITS[name]}]', PARAM_RANGES[name]))
        for name in SENSOR_FIELDS:
            self.declare_parameter(f'noise.{name}', 0.0,
                                   _descriptor(f'sensor model {name} (SI)', (0.0, 1e9)))
        cfg = self._config_from({p.name: p.value for p in self._parameters.values()})
        self._apply_config(cfg, reset=True)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._state_pub = self.create_publisher(ActuatorState, 'state', 10)
        self._cmd_sub = self.create_subscription(ValveCommand, 'valve_command',
                                                 self._on_command, qos_profile_sensor_data)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._msg = ActuatorState()
        self._sequence = 0
        self._reset_pending = False
        self._msg.header.frame_id = str(self._cfg['frame_id'])
        if self._cfg['clock_mode'] == 'lockstep':
            self._clock_pub = self.create_publisher(ClockMsg, '/clock', QoSProfile(depth=10))
            self._clock_msg = ClockMsg()
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(LOCKSTEP_TICK_S, self._on_lockstep_timer, clock=steady)
            self._publish()
        else:
            self._clock_pub = None
            self.create_timer(self._dt, self._on_realtime_timer)
        self.get_logger().info(
            f"plant_sim: {self._cfg['clock_mode']} at {1 / self._dt:.0f} Hz, "
            f"x0 = {self._cfg['initial_position']} m, watchdog {self._cfg['watchdog_s']} s")

    # ------------------------------------------------------------------ configuration
    def _config_from(self, values: dict[str, Any]) -> dict[str, Any]:
        """Validate a full parameter set; raise PlantError naming the offending value."""
        mode = values['clock_mode']
        if mode not in CLOCK_MODES:
            raise PlantError(f'clock_mode = {mode!r} must be one of {CLOCK_MODES}')
        for name, (_, rng, _) in NODE_PARAMS.items():
            value = values[name]
            if rng is not None and not (isinstance(value, (int, float))
                                        and math.isfinite(value) and rng[0] <= value <= rng[1]):
                raise PlantError(f'{name} = {value!r} is outside [{rng[0]}, {rng[1]}]')
        params = PlantParams(**{n: float(values[f'plant.{n}']) for n in FIELD_NAMES}).validate()
        if abs(values['initial_position']) > params.x_stop:
            raise PlantError(f"initial_position = {values['initial_position']!r} m lies beyond "
                             f'the end stops +-{params.x_stop} m')
        sensor = SensorModel(**{n: float(values[f'noise.{n}']) for n in SENSOR_FIELDS})
        dist = Disturbance(float(values['disturbance_time_s']),
                           float(values['disturbance_force_n']))
        return {**{k: values[k] for k in NODE_PARAMS}, 'params': params, 'sensor': sensor,
                'disturbance': dist}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = {p.name: p.value for p in self._parameters.values()}
        values.update({p.name: p.value for p in params})
        for fixed in ('clock_mode', 'rate_hz'):
            if values[fixed] != self._cfg[fixed]:
                return SetParametersResult(successful=False,
                                           reason=f'{fixed} cannot change while running')
        try:
            cfg = self._config_from(values)
        except (PlantError, TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._apply_config(cfg, reset=False)
        return SetParametersResult(successful=True)

    def _apply_config(self, cfg: dict[str, Any], *, reset: bool) -> None:
        """Switch to a validated config; keeps the state and time unless ``reset``."""
        self._cfg = cfg
        self._dt = 1.0 / float(cfg['rate_hz'])
        self._dt_ns = round(self._dt * 1e9)
        if reset:
            self._stepper = PlantStepper(cfg['params'], dt=self._dt)
            self._stepper.reset(initial_state(cfg['params'], float(cfg['initial_position'])))
            self._t_ns = 0
            self._next_clock_ns = 0
            self._pace_wall, self._pace_sim_ns = time.monotonic(), 0
            self._u = 0.0
            self._last_valid_ns = 0
            self._refused = False
            self._watchdog = False
            self._wait_start = self._free_due = time.monotonic()
            self._locked = False
            self._uncommanded = False
            self.lockstep_timeouts = 0
            self._rng = np.random.default_rng(int(cfg['noise_seed']))
            self.watchdog_events = 0
            self.refused_commands = 0
        else:
            state = self._stepper.state
            self._stepper = PlantStepper(cfg['params'], dt=self._dt)
            self._stepper.reset(state)
        self._noisy = any(getattr(cfg['sensor'], n) > 0 for n in SENSOR_FIELDS)
        self._report_ns = round(float(cfg['latency_report_period_s']) * 1e9)
        if reset or not hasattr(self, '_lat_ns'):
            self._lat_ns: list[int] = []
            self._ticks = self._answered = 0
            self._last_stamp_ns = -1
            self._report_start_ns = self.get_clock().now().nanoseconds

    # ------------------------------------------------------------------ commands
    @quiet_after_shutdown
    def _on_command(self, msg: ValveCommand) -> None:
        u = msg.voltage
        u_max = self._cfg['params'].u_max
        if not math.isfinite(u) or abs(u) > u_max:
            self.refused_commands += 1
            self._refused = True
            self._u = 0.0
            self.get_logger().warn(f'refused valve command {u!r} V (|u| must be <= {u_max} V '
                                   'and finite): valve closed (0 V)', throttle_duration_sec=1.0)
        else:
            self._refused = False
            self._u = u
            self._last_valid_ns = self._clock_ns()
        stamp = stamp_ns(msg.header.stamp)
        if self._clock_pub is not None:
            if stamp == self._t_ns:
                if not self._locked:
                    self._locked = True
                    self.get_logger().info('lockstep: a command answered the current state: '
                                           'the loop is closed, each step waits for its command')
                self._advance()
        elif self._report_ns:
            self._lat_ns.append(self.get_clock().now().nanoseconds - stamp)
            if stamp == self._last_stamp_ns:
                self._answered += 1

    def _clock_ns(self) -> int:
        """The sim's clock: sim time in lockstep, the node's (wall) clock in real time."""
        return self._t_ns if self._clock_pub is not None else self.get_clock().now().nanoseconds

    def _command_in_force(self) -> float:
        """The voltage applied over the next period, after the watchdog rule."""
        late = self._clock_ns() - self._last_valid_ns > round(self._cfg['watchdog_s'] * 1e9)
        if late and not self._watchdog:
            self.watchdog_events += 1
            self.get_logger().warn(
                f"no valid valve command for {self._cfg['watchdog_s']} s: valve closed (0 V)",
                throttle_duration_sec=1.0)
        self._watchdog = late
        return 0.0 if (late or self._refused) else self._u

    # ------------------------------------------------------------------ stepping
    def _advance(self) -> None:
        rtf = self._cfg['lockstep_max_rtf']
        if self._clock_pub is not None and self._locked and rtf > 0.0:
            # pace: sim time may lead wall time by the factor rtf (measured from the last
            # re-anchoring, so that a pause does not make the sim race afterwards)
            now = time.monotonic()
            due = self._pace_wall + (self._t_ns - self._pace_sim_ns) * 1e-9 / rtf
            if due > now:
                time.sleep(due - now)
            elif now - due > 0.1:
                self._pace_wall, self._pace_sim_ns = now, self._t_ns
        u = self._command_in_force()
        fd = float(self._cfg['disturbance'].force_at(self._t_ns * 1e-9))
        self._stepper.step(u, fd)
        self._t_ns += self._dt_ns
        self._publish()

    def _publish(self) -> None:
        s = self._stepper.state
        if self._noisy:
            s = self._cfg['sensor'].apply(s, self._rng)
        m = self._msg
        if self._clock_pub is not None:
            stamp = stamp_msg(self._t_ns)
            if self._t_ns >= self._next_clock_ns:
                self._clock_msg.clock = stamp
                self._clock_pub.publish(self._clock_msg)
                self._next_clock_ns = self._t_ns + round(self._cfg['clock_period_s'] * 1e9)
        else:
            stamp = self.get_clock().now().to_msg()
        m.header.stamp = stamp
        m.position, m.velocity = float(s[X]), float(s[V])
        m.pressure_1, m.pressure_2, m.spool_position = float(s[P1]), float(s[P2]), float(s[XV])
        m.supply_pressure = self._cfg['params'].Ps
        m.disturbance_force = float(self._cfg['disturbance'].force_at(self._t_ns * 1e-9))
        status = ActuatorState.STATUS_WATCHDOG if self._watchdog else 0
        status |= ActuatorState.STATUS_COMMAND_REFUSED if self._refused else 0
        if abs(s[X]) >= self._cfg['params'].x_stop - 1e-12:
            status |= ActuatorState.STATUS_END_STOP
        if self._reset_pending:
            status |= ActuatorState.STATUS_RESET
            self._reset_pending = False
        if self._uncommanded:
            status |= ActuatorState.STATUS_UNCOMMANDED
            self._uncommanded = False
        m.status = status
        self._sequence += 1
        m.sequence = self._sequence
        self._state_pub.publish(m)
        self._last_stamp_ns = stamp_ns(stamp)
        self._wait_start = time.monotonic()

    @quiet_after_shutdown
    def _on_realtime_timer(self) -> None:
        self._advance()
        if self._report_ns:
            self._ticks += 1
            now = self.get_clock().now().nanoseconds
            if now - self._report_start_ns >= self._report_ns:
                self._report_latency(now)

    def _report_latency(self, now_ns: int) -> None:
        """Log the latency statistics of the last report period and start a new one."""
        lat = np.array(self._lat_ns, dtype=float) * 1e-6
        span = (now_ns - self._report_start_ns) * 1e-9
        if lat.size:
            p50, p99, worst = np.percentile(lat, 50), np.percentile(lat, 99), lat.max()
        else:
            p50 = p99 = worst = math.nan
        self.get_logger().info(
            f'latency over {span:.1f} s: {lat.size} commands, p50 {p50:.3f} ms, p99 {p99:.3f} '
            f'ms, max {worst:.3f} ms; {self._ticks} ticks, '
            f'{self._ticks - self._answered} not answered before the next tick')
        self._lat_ns.clear()
        self._ticks = self._answered = 0
        self._report_start_ns = now_ns

    @quiet_after_shutdown
    def _on_lockstep_timer(self) -> None:
        """Lockstep: time out a silent commander; while the loop is open, free-run."""
        now = time.monotonic()
        if self._locked:
            timeout = self._cfg['lockstep_timeout_s']
            if self._cmd_sub.get_publisher_count() == 0:
                self._open_loop(now, 'nobody publishes valve_command any more')
            elif now - self._wait_start >= timeout:
                self.lockstep_timeouts += 1
                self.get_logger().error(
                    f'lockstep: no command for the state at t = {self._t_ns * 1e-9:.6f} s '
                    f'within lockstep_timeout_s = {timeout} s (timeout '
                    f'{self.lockstep_timeouts}): advancing without it, states flagged '
                    'STATUS_UNCOMMANDED', throttle_duration_sec=1.0)
                self._open_loop(now, 'the commander is silent')
            else:
                return
        # open loop: real-time pace with the last command; each state so reached is flagged
        steps = 0
        while now >= self._free_due and steps < FREE_RUN_BURST:
            self._uncommanded = True
            self._advance()
            self._free_due += self._dt
            steps += 1
        if now - self._free_due > FREE_RUN_BURST * self._dt:
            self._free_due = now  # fell behind (a busy machine): do not race to catch up

    def _open_loop(self, now: float, why: str) -> None:
        self._locked = False
        self._free_due = now
        self.get_logger().warn(f'lockstep: {why}: running at real-time pace (valve closed by '
                               'the watchdog) until a command answers the current state')

    def on_shutdown(self) -> None:
        """On the way out: leave the valve closed (0 V) and advance no more (the driver
        contract: a real driver commands its valve to 0 V here)."""
        self._u = 0.0
        self.get_logger().info('shutting down: valve closed (0 V)')

    # ------------------------------------------------------------------ reset service
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        x0 = initial_state(self._cfg['params'], float(self._cfg['initial_position']))
        self._stepper.reset(x0)
        self._u = 0.0
        self._refused = False
        self._watchdog = False
        self._reset_pending = True
        if self._clock_pub is not None:
            # lockstep: the reset state is the state of the next period, published now; a
            # command still in flight for the old state carries an old stamp and is ignored
            self._t_ns += self._dt_ns
            self._last_valid_ns = self._clock_ns()
            first_ns = self._t_ns
            self._publish()
        else:
            self._last_valid_ns = self._clock_ns()
            first_ns = self._clock_ns() + self._dt_ns
        response.success = True
        response.message = (f"reset to x = {self._cfg['initial_position']} m at rest, "
                            f'P1 = P2 = {self._cfg["params"].P0:.0f} Pa, valve closed; '
                            f'first state t_ns={first_ns}')
        self.get_logger().info(response.message)
        return response


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run pneu_plant_sim plant_sim``: exit code 0 on Ctrl-C/SIGTERM,
    2 on a bad parameter (see :mod:`pneu_util.lifecycle`)."""
    return run_nodes('plant_sim', lambda: [PlantSimNode()], (PlantError,), args)


if __name__ == '__main__':
    raise SystemExit(main())


__all__ = ['PlantSimNode', 'main']
