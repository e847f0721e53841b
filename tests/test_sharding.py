"""The particle axis sharded over 4 XLA host devices gives the unsharded result."""

import os
import socket
import subprocess
import sys

import pytest

HERE = os.path.dirname(__file__)


@pytest.mark.slow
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


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_train_one_sharded_swarm_through_jax_distributed():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    script = os.path.join(HERE, "scripts", "distributed_train.py")
    port = str(free_port())
    procs = [
        subprocess.Popen(
            [sys.executable, script, port, str(pid)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        for pid in (0, 1)
    ]
    outputs = []
    for proc in procs:
        try:
            out, _ = proc.communicate(timeout=600)
        finally:
            proc.kill()
        outputs.append(out)
        assert proc.returncode == 0, out[-3000:]
    for pid, out in enumerate(outputs):
        assert f"process {pid}: two-process swarm == one-process swarm" in out
