"""A three-tank that is not wncs's: Torricelli's physics of Section 6.1 integrated in Python with
numpy on its own clock, its levels published as std_msgs/Float64 at each tank's rate, its pumps
driven by std_msgs/Float64 commands. What an engineer's own rig looks like to wncs's external
plant (launch_scripts/external_three_tank.yaml maps these topics).

`faults` changes what the plant publishes, in seconds since its first pump command (the suite's
first slot): `bias` adds to a tank's published level, `silence` stops a topic. With
`controller=True` the plant has its own PI loops (Section 6.1's gains, every 24 ms, on its
published levels of tanks 1 and 2) and publishes their commands on the pump topics instead of
reading them; its run time then counts from `start()`.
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
    def __init__(self, faults=(), controller=False):
        super().__init__("python_three_tank")
        x3 = (A1 ** 2 * 0.30 + A3 ** 2 * 0.20) / (A1 ** 2 + A3 ** 2)
        self.x = np.array([0.30, 0.20, x3])
        self.u = [q(A1, 0.30 - x3), q(A2, 0.20) - q(A3, x3 - 0.20)]
        self.faults = list(faults)
        self.t = time.monotonic()
        self.t0 = None
        self.commands = 0
        self.last_command = None
        self.longest_gap = 0.0
        self.published = [0, 0, 0]
        self.pubs = [self.create_publisher(Float64, f"/plant/tank{i + 1}/level", 10) for i in range(3)]
        self.last = [0.30, 0.20]
        if controller:
            self.integrators = list(self.u)
            self.pumps = [self.create_publisher(Float64, f"/plant/pump{p + 1}", 10) for p in range(2)]
            self.create_timer(0.024, self.control)
        else:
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
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now
        else:
            self.longest_gap = max(self.longest_gap, now - self.last_command)
        self.last_command = now

    def start(self):
        """The run's time 0 (with its own controller)."""
        self.t0 = time.monotonic()

    def control(self):
        """Its own PI loops on the levels it published last: u = sat(u_I + Kp e)."""
        self.advance()
        for p, (setpoint, u_max) in enumerate([(0.30, 1.2417e-4), (0.20, 1.2188e-4)]):
            e = setpoint - self.last[p]
            raw = self.integrators[p] + 5e-4 * e
            u = min(max(raw, 0.0), u_max)
            if raw == u:
                self.integrators[p] += 0.5e-4 * 0.024 * e
            self.u[p] = u
            self.pumps[p].publish(Float64(data=float(u)))
        self.commands += 1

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
        if i < 2:
            self.last[i] = level
        self.pubs[i].publish(Float64(data=float(level)))
        self.published[i] += 1
