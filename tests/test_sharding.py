"""The particle axis sharded over 4 XLA host devices gives the unsharded result."""

import os
import subprocess
import sys

HERE = os.path.dirname(__file__)


def test_sharded_training_on_four_host_devices_equals_one_device():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    result = subprocess.run(
        [sys.executable, os.path.join(HERE, "scripts", "sharded_train.py")],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "sharded == unsharded" in result.stderr
