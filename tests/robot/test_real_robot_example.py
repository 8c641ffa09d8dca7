"""docs/real-robot.md's example runs as written: a rendered RGB-D frame -> map -> 3D target -> two keyframes."""

import os
import re
import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "real_robot.py"


def test_the_real_robot_example_runs(tiny_bundle):
    done = subprocess.run([sys.executable, str(EXAMPLE), "--bundle", str(tiny_bundle.path), "--seed", "1"],
                          capture_output=True, text=True, timeout=300, env={**os.environ, "MUJOCO_GL": "egl"})
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert re.match(r"'handle of the cabinet -- region to grasp and pull open': peak \(\d+, \d+\)", lines[0]), lines
    assert [line.split(":")[0] for line in lines[1:]] == ["keyframe before", "keyframe onto"]
