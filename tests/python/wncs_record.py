"""A lockstep run recorded by `wncs bag record`, for the bag tests over DDS (test_bag.py) and over
Zenoh (test_zenoh.py)."""

import signal
import subprocess
import time
from pathlib import Path

WNCS = Path(__file__).resolve().parents[2] / "target" / "debug" / "wncs"


def record_run(launch, bag, out, env):
    """Records the lockstep run of `launch` (`wncs launch`, its outputs in `out`) with `wncs bag
    record` into `bag`, stopping the recorder with SIGINT once the suite has ended. Returns the
    suite's stderr. Asserts that the recorder starts and both exit 0; the recorder never outlives
    the call."""
    rec = subprocess.Popen([str(WNCS), "bag", "record", "--launch", str(launch), "--out", str(bag)],
                           stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = rec.stderr.readline()
        assert "recording" in line, line
        suite = subprocess.run([str(WNCS), "launch", str(launch), "--out", str(out), "--start-delay", "3"],
                               capture_output=True, text=True, env=env, timeout=300)
        assert suite.returncode == 0, suite.stderr[-3000:]
        time.sleep(0.5)
        rec.send_signal(signal.SIGINT)
        _, err = rec.communicate(timeout=60)
        assert rec.returncode == 0, err
        return suite.stderr
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.communicate()
