"""A one-hour bag of the external three-tank's topics (launch_scripts/external_three_tank.yaml), written
by rosbags: three levels at 100 Hz (the equilibrium of Section 6.1 with 0.5 mm of noise, +5 cm on
tank 2 from 1200 s to 1800 s), two pumps at 10 Hz (the flows that hold it).
Usage: make_bag.py DIR MCAP|SQLITE3"""
import sys

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

path, storage = sys.argv[1], sys.argv[2]
store = get_typestore(Stores.LATEST)
F = store.types["std_msgs/msg/Float64"]
t0 = 1_700_000_000 * 10**9
S, SN, G = 0.0154, 5.0e-5, 9.81
A1, A2, A3 = 0.399, 0.799, 0.520
x3 = (A1 ** 2 * 0.30 + A3 ** 2 * 0.20) / (A1 ** 2 + A3 ** 2)
q = lambda a, dh: a * SN * (2 * G * abs(dh)) ** 0.5 * (1 if dh >= 0 else -1)
levels = [0.30, 0.20, x3]
flows = [q(A1, 0.30 - x3), q(A2, 0.20) - q(A3, x3 - 0.20)]
with Writer(path, version=9, storage_plugin=StoragePlugin[storage]) as w:
    conns = [w.add_connection(f"/plant/tank{i}/level", "std_msgs/msg/Float64", typestore=store) for i in (1, 2, 3)]
    pumps = [w.add_connection(f"/plant/pump{p}", "std_msgs/msg/Float64", typestore=store) for p in (1, 2)]
    rng = np.random.default_rng(1)
    for k in range(360_000):
        t = t0 + k * 10_000_000
        for i, c in enumerate(conns):
            v = levels[i] + 5e-4 * rng.standard_normal() + (0.05 if i == 1 and 120_000 <= k < 180_000 else 0.0)
            w.write(c, t + i * 1000, bytes(store.serialize_cdr(F(data=float(v)), "std_msgs/msg/Float64")))
        if k % 10 == 0:
            for p, c in enumerate(pumps):
                w.write(c, t + 5000, bytes(store.serialize_cdr(F(data=flows[p]), "std_msgs/msg/Float64")))
