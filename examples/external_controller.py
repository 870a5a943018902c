"""A controller node of your own in plain rclpy: the symmetric-optimum PI (seed (2.36)) with the
arithmetic of controller.type pi. README, "A controller node of your own", says how to start it."""
import math

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState

DATA = QoSProfile(depth=10000)  # reliable, volatile (rclpy's defaults), deep: as the bench's
CONTROL = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)  # graph handshake
DEFAULTS = {"T_s": 62.5e-6, "n_p": 3, "L_d": 4.8e-3, "L_q": 7.2e-3, "u_max": 220.0,
            "angle_advance": 1.5, "hold": "ab"}  # the demo's; the bench prints the run's
INPUTS = {"i_s_abc_meas": Vector3Stamped, "rotor_meas": JointState, "i_s_dq_ref": Vector3Stamped}


class ExternalPI(Node):
    def __init__(self):
        super().__init__("external_pi")
        p = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        self.T_s, self.n_p, self.u_max, self.hold = p["T_s"], p["n_p"], p["u_max"], p["hold"]
        self.adv, self.T_ns = p["angle_advance"], round(p["T_s"] * 1e9)
        self.V = [L / (4.0 * self.T_s) for L in (p["L_d"], p["L_q"])]  # V_R (V/A)
        self.K = [V * self.T_s / (8.0 * self.T_s) for V in self.V]  # V_R T_s / T_n
        self.x, self.slots, self.done = [0.0, 0.0], {}, False
        self.cmd = self.create_publisher(Vector3Stamped, f"u_s_{self.hold}_cmd", DATA)
        self.ready = self.create_publisher(DiagnosticArray, "graph_ready", CONTROL)
        for topic, kind in INPUTS.items():
            self.create_subscription(kind, topic, lambda m, t=topic: self.add(t, m), DATA)
        self.create_subscription(DiagnosticArray, "run_end", self.on_end, CONTROL)
        self.timer = self.create_timer(0.05, self.register)

    def register(self):  # once the plant and the recorder read our command
        if self.cmd.get_subscription_count() >= 2:
            self.timer.cancel()
            self.ready.publish(DiagnosticArray(status=[DiagnosticStatus(
                name="controller", values=[KeyValue(key="phase", value="armed")])]))

    def on_end(self, msg):  # the recorder closed the bag: the run is over
        self.done |= any(s.name == "recorder" and KeyValue(key="kind", value="end") in s.values
                         for s in msg.status)

    def add(self, topic, msg):  # join the three inputs of one period by their stamp
        t = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.slots.setdefault(t, {})[topic] = msg
        if len(self.slots[t]) == len(INPUTS):
            self.step(t, **self.slots.pop(t))

    def step(self, t, i_s_abc_meas, rotor_meas, i_s_dq_ref):
        i, rotor, ref = i_s_abc_meas.vector, rotor_meas, i_s_dq_ref.vector
        th, w = self.n_p * rotor.position[0], self.n_p * rotor.velocity[0]  # electrical
        al, be = (2.0 * i.x - i.y - i.z) / 3.0, (i.y - i.z) / math.sqrt(3.0)  # Clarke
        c, s = math.cos(th), math.sin(th)
        e = [ref.x - (c * al + s * be), ref.y - (-s * al + c * be)]  # i*[k] - i[k] in dq
        dx = [K * ek for K, ek in zip(self.K, e)]
        un = [V * ek + x + d for V, ek, x, d in zip(self.V, e, self.x, dx)]
        norm = math.hypot(*un)
        u = un if norm <= self.u_max else [v * (self.u_max / norm) for v in un]
        ex = [un[0] - u[0], un[1] - u[1]]  # clipped: drop the integration outwards
        if (n := math.hypot(*ex)) > 1e-9 * max(1.0, norm):
            p = max(0.0, dx[0] * (ex[0] / n) + dx[1] * (ex[1] / n))
            dx = [dx[0] - p * (ex[0] / n), dx[1] - p * (ex[1] / n)]
        self.x = [x + d for x, d in zip(self.x, dx)]
        c, s = math.cos(th_u := th + self.adv * w * self.T_s), math.sin(th_u)  # advanced angle
        out = Vector3Stamped()
        out.header.stamp.sec, out.header.stamp.nanosec = divmod(t + self.T_ns, 10**9)  # t_k+1
        out.header.frame_id = "alpha_beta" if self.hold == "ab" else "dq"
        out.vector.x, out.vector.y = (c * u[0] - s * u[1], s * u[0] + c * u[1]) \
            if self.hold == "ab" else u
        self.cmd.publish(out)


if __name__ == "__main__":
    rclpy.init()
    node = ExternalPI()
    while rclpy.ok() and not node.done:
        rclpy.spin_once(node, timeout_sec=0.1)
    rclpy.shutdown()
