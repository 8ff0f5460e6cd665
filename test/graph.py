"""Helpers for tests that run the package's executables in their own processes over DDS."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time


def executable(name: str) -> str:
    """Path of an installed console script of this package (in the venv's bin)."""
    path = Path(sys.executable).parent / name
    if not path.exists():
        raise FileNotFoundError(f'{path} not found: install the package (make install)')
    return str(path)


class Proc:
    """A node in its own process; output goes to a log file in ``log_dir``."""

    def __init__(self, name: str, args, env: dict, log_dir):
        self.name = name
        self.log_path = Path(log_dir) / f'{name}.log'
        self._log = open(self.log_path, 'w')
        self.popen = subprocess.Popen([executable(args[0])] + list(args[1:]), env=env,
                                      stdout=self._log, stderr=subprocess.STDOUT,
                                      start_new_session=True)

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, sig=signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` and wait; return the exit code (kill after ``timeout``)."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait()
        self._log.close()
        return self.popen.returncode


def wait_for(predicate, timeout: float, period: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` [s] passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())
