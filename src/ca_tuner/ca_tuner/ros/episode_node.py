"""Run episodes against a live axis over ROS: set gains, reset, drive setpoints, record a bag.

:class:`EpisodeRunner` is the ROS side shared by the ``tuner`` node, ``make demo`` and the
system tests. It talks only to what a real axis also offers (``state``, ``valve_command``,
``setpoint``, ``controller_state``, the controller's parameter services); the sim's
``plant_sim/reset`` service is used when it exists, otherwise the runner waits for the axis to
come to rest. The time base of an episode is the state stamps (sim time in lockstep). What the
runner does with the messages (the bag, the waits, the episodes) is its ROS-free base
:class:`~ca_tuner.tuning.episode_driver.EpisodeDriver`, the rules that judge an episode the
monitors of :mod:`ca_tuner.tuning.episode_monitor`; this node supplies the messages, the
publisher, the service and parameter clients and the spinning threads. About 180 lines, not
150: two rclpy nodes (the streams, and apart from them the service clients), each spun in a
thread of its own, and the controller's and the plant's parameter calls.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from typing import Any

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import serialize_message

from ca_tuner.errors import TunerError
from ca_tuner.tuning.episode_driver import EpisodeDriver
from ca_tuner.tuning.episode_monitor import (
    UNCOMMANDED,
    EpisodeResult,
    SafetyLimits,
    profile_function,
    step_profile,
)
from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint, ValveCommand
from pneu_msgs.srv import Reset
from pneu_util.resend import NoAnswer, call_until_answered
from pneu_util.stamps import stamp_msg, stamp_ns

#: wall time [s] after which an unanswered service request is sent again
RESEND_S = 3.0
#: queue depth of the recorded streams [messages]
DEPTH = 10_000


class EpisodeRunner(Node, EpisodeDriver):
    """An rclpy node that drives episodes on one axis (namespace ``ns``).

    Spins in a background thread; the public methods (:class:`EpisodeDriver`'s and the
    parameter calls here) block until done and are meant to be called from the main thread.
    """

    def __init__(self, ns: str = '', *, use_sim_time: bool = True, name: str = 'episode_runner'
                 ) -> None:
        sim_time = [Parameter('use_sim_time', value=use_sim_time)]
        Node.__init__(self, name, namespace=ns or '/', parameter_overrides=sim_time)
        EpisodeDriver.__init__(self, ns)
        self._sp_pub = self.create_publisher(PositionSetpoint, 'setpoint', QoSProfile(depth=10))
        # best effort (matches any publisher) with deep queues (10 s at 1 kHz) so that a
        # runner starved of CPU for a while catches up instead of losing states
        deep = QoSProfile(depth=DEPTH, reliability=qos_profile_sensor_data.reliability)
        self.create_subscription(ActuatorState, 'state', self.on_state, deep)
        self.create_subscription(ValveCommand, 'valve_command', self.on_valve_command, deep)
        self.create_subscription(ControllerState, 'controller_state', self.on_controller_state,
                                 QoSProfile(depth=DEPTH))
        # service clients live on a node of their own with its own executor thread: this node
        # is flooded by the 1 kHz streams (and lags behind a lockstep sim), answers must not
        self._svc = rclpy.create_node(f'{name}_services', namespace=ns or '/',
                                      parameter_overrides=sim_time)
        self._params = AsyncParameterClient(self._svc, f'{self.ns}/controller')
        self._reset = self._svc.create_client(Reset, f'{self.ns}/plant_sim/reset')
        self._plant_params = AsyncParameterClient(self._svc, f'{self.ns}/plant_sim')
        self._lockstep: bool | None = None
        # the standard executor for the few service answers (they are rare; speed does not
        # matter here): with the experimental EventsExecutor a fresh tuner was seen to get no
        # answer to seven requests in 20 s (the cause is not proven)
        self._svc_executor = SingleThreadedExecutor()
        self._svc_executor.add_node(self._svc)
        self._executor = EventsExecutor()
        self._executor.add_node(self)
        self._spinning = True
        self._threads = [threading.Thread(target=self._spin_loop, args=(ex,), daemon=True)
                         for ex in (self._executor, self._svc_executor)]
        for thread in self._threads:
            thread.start()

    def _spin_loop(self, executor: Any) -> None:
        """Spin ``executor`` in this thread until :meth:`close`. An exception out of
        ``spin_once`` (rclpy raises InvalidHandle when an entity is destroyed while the
        executor waits on it) is logged and the loop goes on: a thread that ended here left
        the runner deaf (a service answer never arrived; seen as 'no answer within 20 s')."""
        while self._spinning and rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.05)
            except Exception as err:  # noqa: BLE001 - keep the runner alive, say why
                if not (self._spinning and rclpy.ok()):
                    return
                self.get_logger().warn(f'episode runner: spin_once failed: {err!r}',
                                       throttle_duration_sec=1.0)

    def _call(self, request: Callable[[], Any], timeout_s: float, what: str) -> Any:
        """The answer to ``request()``, sent again while unanswered (an answer can be lost
        on a busy machine; see :mod:`pneu_util.resend`)."""
        try:
            return call_until_answered(request, timeout_s, what, resend_s=RESEND_S,
                                       on_resend=self.get_logger().warn)
        except NoAnswer as err:
            raise TunerError(str(err)) from None

    # ------------------------------------------------------------------ primitives
    def _send_setpoint(self, position_m: float, stamp_ns: int | None) -> PositionSetpoint:
        msg = PositionSetpoint(position=position_m)
        msg.header.stamp = (self.get_clock().now().to_msg() if stamp_ns is None
                            else stamp_msg(stamp_ns))
        self._sp_pub.publish(msg)
        return msg

    def _serialize(self, msg: Any) -> bytes:
        return serialize_message(msg)

    def _call_reset(self) -> tuple[bool, str, int]:
        res = self._call(lambda: self._reset.call_async(Reset.Request()), 20.0, 'plant reset')
        return bool(res.success), str(res.message), stamp_ns(res.first_stamp)

    def _links_ready(self) -> Mapping[str, bool]:
        return {'controller parameters': self._params.services_are_ready(),
                'setpoint subscriber': self._sp_pub.get_subscription_count() > 0}

    def has_reset(self) -> bool:
        """Whether the axis offers the sim's ``plant_sim/reset`` service."""
        return self._reset.wait_for_service(timeout_sec=2.0)

    def plant_is_lockstep(self, timeout_s: float = 10.0) -> bool:
        """Whether the axis is the sim in lockstep (its ``clock_mode`` parameter; read once).
        False for an axis without the sim's parameters (a real driver)."""
        if self._lockstep is None:
            if not self._plant_params.wait_for_services(timeout_sec=2.0):
                self._lockstep = False
            else:
                res = self._call(lambda: self._plant_params.get_parameters(['clock_mode']),
                                 timeout_s, 'get_parameters of plant_sim')
                self._lockstep = res.values[0].string_value == 'lockstep'
        return self._lockstep

    # ------------------------------------------------------------------ controller parameters
    def set_gains(self, values: Mapping[str, Any], timeout_s: float = 20.0) -> tuple[bool, str]:
        """Set controller parameters in one ``set_parameters_atomically`` call.

        Returns ``(successful, reason)``; a refusal is not an exception.
        """
        params = [Parameter(k, value=v) for k, v in values.items()]
        result = self._call(lambda: self._params.set_parameters_atomically(params), timeout_s,
                            'set_parameters_atomically')
        return bool(result.result.successful), str(result.result.reason)

    def get_params(self, names: list[str], timeout_s: float = 20.0) -> dict[str, Any]:
        """Read controller parameters."""
        result = self._call(lambda: self._params.get_parameters(names), timeout_s,
                            'get_parameters')
        return {n: Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                for n, v in zip(names, result.values, strict=True)}

    def close(self) -> None:
        """Stop spinning and destroy the nodes."""
        self._spinning = False
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._svc_executor.shutdown(timeout_sec=1.0)
        self._svc.destroy_node()
        self.destroy_node()


__all__ = ['UNCOMMANDED', 'EpisodeResult', 'EpisodeRunner', 'SafetyLimits', 'profile_function',
           'step_profile']
