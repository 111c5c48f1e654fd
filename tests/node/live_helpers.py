"""Running `pierlio live` as a subprocess in the tests: a parameter file, start, wait until running, stop."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-c", "from pierlio.app.cli import main; main()"]


def simulate_under_pier(out: Path, duration_s: int, seed: int) -> Path:
    """A simulated under-pier bag in 30 cm waves, made through the CLI as a user would."""
    options = ["--duration", str(duration_s), "--wave-height", "0.3", "--seed", str(seed)]
    done = subprocess.run([*CLI, "simulate", "under-pier", "--out", str(out), *options], cwd=REPO,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return out


def write_params(path: Path, params: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump({"pierlio": {"ros__parameters": params}}, sort_keys=False))
    return path


class LiveProcess:
    """`pierlio live --config FILE --backend dds` with its output collected in the background."""

    def __init__(self, config: Path) -> None:
        self.proc = subprocess.Popen(
            [*CLI, "live", "--config", str(config), "--backend", "dds"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        self.lines: list[str] = []
        self._running = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            if "pierlio live: running" in line:
                self._running.set()

    def wait_running(self, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not self._running.wait(0.05):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError("pierlio live did not start:\n" + "\n".join(self.lines))

    def stop(self, sig: signal.Signals = signal.SIGINT, timeout_s: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError("pierlio live did not stop:\n" + "\n".join(self.lines)) from None
        self._reader.join(2.0)
        return code

    def output(self) -> str:
        return "\n".join(self.lines)
