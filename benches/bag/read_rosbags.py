"""The peer of `wncs estimate --bag`: rosbags only reading and deserialising every message of the bag."""
import sys, time
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
t = time.perf_counter()
n = 0
with AnyReader([Path(sys.argv[1])], default_typestore=get_typestore(Stores.LATEST)) as r:
    for c, ts, raw in r.messages():
        r.deserialize(raw, c.msgtype).data
        n += 1
print(f"{n} messages in {time.perf_counter() - t:.2f} s")
