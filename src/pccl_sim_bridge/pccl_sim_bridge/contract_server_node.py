"""The ROS half of ``contract_server``: the contract's topics and service, once for every arm.

``ContractNodeMixin`` goes before ``rclpy.node.Node`` in an arm node's bases. It creates the
contract's entities (``open_contract``), implements ``contract_server.ContractPort`` on them, and
hands every ``pccl/joint_increment`` and ``pccl/reset`` to the node's ``ArmContractServer``
(``self.contract``). Commands and answers travel as serialized bytes (``pccl_msgs_py.wire``):
the standard sensor_msgs/JointState and geometry_msgs/PoseStamped on the wire, without building
rclpy message objects on every step.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.service import Service
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from pccl_msgs_py.contract import (
    ARM_STATUS_TOPIC,
    EE_POSE_TOPIC,
    JOINT_INCREMENT_TOPIC,
    JOINT_STATES_TOPIC,
    RESET_SERVICE,
    ContractError,
)
from pccl_msgs_py.qos import LOCKSTEP_QOS, STATUS_QOS
from pccl_msgs_py.wire import decode_joint_state, encode_joint_state, encode_pose
from pccl_sim_bridge.contract_server import Answer, ArmContractServer, ResetReply, StatusReport


class DeferredResponses:
    """Answer a service later, because the EventsExecutor runs no coroutine callbacks.

    The callback returns ``marker``, the request's header is kept, and ``respond_all`` sends
    the real response to every kept request. The executor calls
    ``service.send_response(returned, header)`` right after the callback; this replaces that
    method on the one service object, forwarding real responses.
    """

    def __init__(self, service: Service) -> None:
        self._send = service.send_response
        self.marker = service.srv_type.Response()
        self.waiting: list[object] = []
        service.send_response = self._intercept

    def _intercept(self, response: object, header: object) -> None:
        if response is self.marker:
            self.waiting.append(header)
        else:
            self._send(response, header)

    def respond_all(self, response: object) -> int:
        """Send ``response`` to every kept request; how many there were."""
        headers, self.waiting = self.waiting, []
        for header in headers:
            self._send(response, header)
        return len(headers)


class ContractNodeMixin:
    """Serves the contract's topics and service of a Node from its ``ArmContractServer``.

    The node sets ``self.contract`` and calls ``open_contract`` once it is ready to serve.
    """

    contract: ArmContractServer
    hardware_id: str = "ur5e"
    """``hardware_id`` of the node's DiagnosticStatus reports."""

    def open_contract(self) -> None:
        """Create the publishers, the command subscription and the reset service."""
        self._joint_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, LOCKSTEP_QOS)
        self._pose_pub = self.create_publisher(PoseStamped, EE_POSE_TOPIC, LOCKSTEP_QOS)
        self._status_pub = self.create_publisher(DiagnosticStatus, ARM_STATUS_TOPIC,
                                                 STATUS_QOS)
        self.create_subscription(JointState, JOINT_INCREMENT_TOPIC, self._on_increment,
                                 LOCKSTEP_QOS, raw=True)
        service = self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        self._deferred = DeferredResponses(service)

    @property
    def _last_stamp_ns(self) -> int:
        """The newest accepted command's stamp (ns), -1 before the first."""
        return self.contract.last_stamp_ns

    # -- callbacks ---------------------------------------------------------------------------
    def _on_increment(self, raw: bytes) -> None:
        if not self.context.ok():  # shutting down: publishers are gone
            return
        try:
            command = decode_joint_state(raw)
        except ContractError as exc:
            self.contract.refuse_unreadable(str(exc))
            return
        self.contract.handle_command(command.names, command.position, command.stamp_ns)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        reply = self.contract.handle_reset()
        if reply is None:
            return self._deferred.marker  # answered by respond_reset once the arm is there
        response.success = reply.success
        response.message = reply.message
        return response

    # -- ContractPort ------------------------------------------------------------------------
    def publish_answer(self, answer: Answer) -> None:
        """Publish ``joint_states`` and ``pccl/ee_pose`` under the answer's stamp."""
        self._joint_pub.publish(encode_joint_state(answer.stamp_ns, answer.position,
                                                   answer.velocity, answer.effort))
        self._pose_pub.publish(encode_pose(answer.stamp_ns, answer.ee_position,
                                           answer.ee_quat_xyzw))

    def publish_report(self, report: StatusReport) -> None:
        """Log the report as a warning and publish it on ``pccl/arm_status``."""
        self.get_logger().warning(report.text)
        status = DiagnosticStatus(level=DiagnosticStatus.WARN,
                                  name=self.get_fully_qualified_name(), message=report.text,
                                  hardware_id=self.hardware_id)
        status.values = [KeyValue(key=k, value=v) for k, v in report.values]
        self._status_pub.publish(status)

    def respond_reset(self, reply: ResetReply) -> None:
        """Answer the ``pccl/reset`` requests waiting for the arm."""
        self._deferred.respond_all(Trigger.Response(success=reply.success,
                                                    message=reply.message))
