"""A three-tank that is not wncs's: Torricelli's physics of Section 6.1 integrated in Python with
numpy on its own clock, its levels published as std_msgs/Float64 at each tank's rate, its pumps
driven by std_msgs/Float64 commands. What an engineer's own rig looks like to wncs's external
plant (launch_scripts/external_three_tank.yaml maps these topics).

`faults` changes what the plant publishes, in seconds since its first pump command (the suite's
first slot): `bias` adds to a tank's published level, `silence` stops a topic.
"""

import time

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64

S, SN, G = 0.0154, 5.0e-5, 9.81
A1, A2, A3 = 0.399, 0.799, 0.520
T_CYC = (0.008, 0.012, 0.024)
STEP = 1e-3


def q(a, dh):
    return a * SN * np.sign(dh) * np.sqrt(2 * G * abs(dh))


def rhs(x, u):
    q13, q32, q20 = q(A1, x[0] - x[2]), q(A3, x[2] - x[1]), q(A2, max(x[1], 0.0))
    return np.array([u[0] - q13, u[1] + q32 - q20, q13 - q32]) / S


class ThreeTankPlant(Node):
    def __init__(self, faults=()):
        super().__init__("python_three_tank")
        x3 = (A1 ** 2 * 0.30 + A3 ** 2 * 0.20) / (A1 ** 2 + A3 ** 2)
        self.x = np.array([0.30, 0.20, x3])
        self.u = [q(A1, 0.30 - x3), q(A2, 0.20) - q(A3, x3 - 0.20)]
        self.faults = list(faults)
        self.t = time.monotonic()
        self.t0 = None
        self.commands = 0
        self.published = [0, 0, 0]
        self.pubs = [self.create_publisher(Float64, f"/plant/tank{i + 1}/level", 10) for i in range(3)]
        for p in range(2):
            self.create_subscription(Float64, f"/plant/pump{p + 1}", lambda m, p=p: self.command(p, m.data), 10)
        for i in range(3):
            self.create_timer(T_CYC[i], lambda i=i: self.publish(i))

    def advance(self):
        """Integrates from the last time to now (RK4, 1 ms steps, the last one shorter)."""
        now = time.monotonic()
        while self.t < now:
            h = min(STEP, now - self.t)
            k1 = rhs(self.x, self.u)
            k2 = rhs(self.x + h / 2 * k1, self.u)
            k3 = rhs(self.x + h / 2 * k2, self.u)
            k4 = rhs(self.x + h * k3, self.u)
            self.x = np.maximum(self.x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), 0.0)
            self.t += h

    def command(self, p, value):
        self.advance()
        self.u[p] = max(value, 0.0)
        self.commands += 1
        if self.t0 is None:
            self.t0 = time.monotonic()

    def run_time(self):
        return None if self.t0 is None else time.monotonic() - self.t0

    def publish(self, i):
        self.advance()
        t = self.run_time()
        level = self.x[i]
        for kind, tank, start, end, value in self.faults:
            if tank == i and t is not None and start <= t < end:
                if kind == "silence":
                    return
                level += value
        self.pubs[i].publish(Float64(data=float(level)))
        self.published[i] += 1
