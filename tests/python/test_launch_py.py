"""The ros2 launch files (launch_scripts/*.launch.py) start what the built-in launcher starts.

ROS 2's `launch` package has no wheel on the package registry, so `ros2 launch` itself cannot
run here; what these tests check is everything the launch files do besides calling `launch`:

1. every `*.launch.py` compiles, defines `generate_launch_description` and names an existing
   built-in launch file (the same scenario and parameter files);
2. `wncs_launch.node_commands` (the node list and command lines, from `wncs-node launch
   --list-nodes`) run as separate processes, the way `ExecuteProcess` runs them, give the
   same run as the built-in launcher: identical trace.csv and summary estimates;
3. launch arguments reach the command lines; a bad launch file fails with wncs-node's
   message naming the file.

Run by scripts/pytest inside a private network namespace.
"""

import ast
import csv
import json
import os
import py_compile
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "launch_scripts"
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
SHORT = ROOT / "nodes" / "tests" / "data" / "noisy_short_launch.yaml"
ENV = {**os.environ, "ROS_DISTRO": "kilted"}

sys.path.insert(0, str(LAUNCH))
import wncs_launch  # noqa: E402


@pytest.mark.parametrize("path", sorted(LAUNCH.glob("*.launch.py")), ids=lambda p: p.name)
def test_launch_file_names_its_yaml(path, tmp_path):
    py_compile.compile(str(path), cfile=str(tmp_path / "c.pyc"), doraise=True)
    tree = ast.parse(path.read_text())
    funcs = {f.name: f for f in tree.body if isinstance(f, ast.FunctionDef)}
    assert "generate_launch_description" in funcs
    calls = [n for n in ast.walk(funcs["generate_launch_description"]) if isinstance(n, ast.Call)]
    names = [c.args[0].value for c in calls if getattr(c.func, "id", None) == "generate"]
    assert names == [path.name.replace(".launch.py", ".yaml")]
    assert (LAUNCH / names[0]).is_file()
    # The listed nodes of that file: what `ros2 launch` would start (a `coupled_lti` plant's
    # nodes are its sub-systems, s1..s3 for Example 1).
    nodes = wncs_launch.node_commands(names[0], exe=str(NODE_EXE))
    plant = {"s1", "s2", "s3"} if names[0] == "example_1.yaml" else {"tank1", "pump1"}
    assert {"clock", "supervisor"} | plant <= {n for n, _ in nodes}


def run_listed(out):
    """Every listed node of SHORT as its own process; their exit codes."""
    nodes = wncs_launch.node_commands(str(SHORT), {"out": out}, exe=str(NODE_EXE))
    procs = [(name, subprocess.Popen(argv, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)) for name, argv in nodes]
    codes = {}
    for name, p in procs:
        try:
            _, err = p.communicate(timeout=240)
        except subprocess.TimeoutExpired:
            for _, q in procs:
                q.kill()
            pytest.fail(f"{name} did not finish")
        codes[name] = (p.returncode, err[-2000:])
    return codes


def test_listed_commands_run_the_same_suite(tmp_path):
    listed, builtin = tmp_path / "listed", tmp_path / "builtin"
    codes = run_listed(listed)
    assert all(c == 0 for c, _ in codes.values()), codes
    r = subprocess.run([str(NODE_EXE), "launch", str(SHORT), "--out", str(builtin)], env=ENV,
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [list(csv.reader(open(d / "trace.csv"))) for d in (listed, builtin)]
    assert len(rows[0]) > 100
    assert rows[0] == rows[1]
    summaries = [json.loads((d / "summary.json").read_text()) for d in (listed, builtin)]
    assert summaries[0]["faults"] == summaries[1]["faults"]


def test_launch_arguments_reach_the_command_lines():
    nodes = dict(wncs_launch.node_commands(str(SHORT), {"mode": "realtime", "periods": 7, "out": "o",
                                                       "start_delay": "", "realtime_priority": 20},
                                              exe=str(NODE_EXE)))
    for name, argv in nodes.items():
        assert argv[0] == str(NODE_EXE)
        assert argv[argv.index("--realtime-priority") + 1] == "20"
        assert argv[argv.index("--node") + 1] == name
        assert argv[argv.index("--mode") + 1] == "realtime"
        assert argv[argv.index("--periods") + 1] == "7"
        assert ("--out" in argv) == (name == "supervisor")


def test_bad_launch_file_names_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("launch:\n  scenario: nowhere.yaml\n")
    with pytest.raises(subprocess.CalledProcessError) as e:
        wncs_launch.node_commands(str(bad), exe=str(NODE_EXE))
    assert "nowhere.yaml" in e.value.stderr
