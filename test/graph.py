"""Helpers for tests that run the package's executables in their own processes over DDS."""

import os
from pathlib import Path
import signal
import subprocess
import time

from puma_osc import paths


def command(name: str) -> list:
    """The argv that runs an executable of this package (``puma_osc.paths.executable``: the
    venv's console script after ``make install``, else the checkout's module)."""
    return paths.executable(name)


def executable(name: str) -> str:
    """Path of an installed executable of this package (``command`` when it is one file)."""
    argv = paths.executable(name)
    if len(argv) != 1:
        raise FileNotFoundError(f'{name}: not installed (make install); from the checkout it '
                                f'runs as {argv[:2]}...: use graph.command')
    return argv[0]


class Proc:
    """A node in its own process; output goes to a log file in ``log_dir``."""

    def __init__(self, name: str, args, env: dict, log_dir):
        self.name = name
        self.log_path = Path(log_dir) / f'{name}.log'
        self._log = open(self.log_path, 'w')
        self.popen = subprocess.Popen(command(args[0]) + list(args[1:]), env=env,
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
