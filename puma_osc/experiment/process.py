"""One node (or any command) in its own process, its output in a log file.

The one process wrapper of the package: bringup, the benchmarks and the tests start their
nodes with it.
"""

import os
from pathlib import Path
import signal
import subprocess

STOP_TIMEOUT_S = 20.0
"""[s] a stopped process is given this long to exit before it is killed."""


class Process:
    """``argv`` run in a session of its own (so a kill reaches its children), stdout and
    stderr in ``log_dir/<name>.log``."""

    def __init__(self, name: str, argv: list, env: dict, log_dir):
        self.name = name
        self.argv = list(argv)
        self.log_path = Path(log_dir) / f'{name}.log'
        self._log = open(self.log_path, 'w')
        self.popen = subprocess.Popen(self.argv, env=env, stdout=self._log,
                                      stderr=subprocess.STDOUT, start_new_session=True)
        self._signalled = False

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self) -> str:
        """What the process wrote so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def tail(self, n: int = 15) -> str:
        """The last ``n`` lines of the log, indented (for error messages)."""
        return '\n'.join(f'    {line}' for line in self.log().splitlines()[-n:])

    def interrupt(self, sig=signal.SIGINT):
        """Send ``sig`` (SIGINT: the node's clean shutdown) once, without waiting: a second one
        would interrupt the shutdown itself."""
        if self.popen.poll() is None and not self._signalled:
            self.popen.send_signal(sig)
            self._signalled = True

    def stop(self, sig=signal.SIGINT, timeout: float = STOP_TIMEOUT_S) -> int:
        """Send ``sig`` (unless sent already) and wait for the exit; kill the session after
        ``timeout`` [s]. Returns the exit code."""
        if self.popen.poll() is None:
            if sig == signal.SIGKILL:
                os.killpg(self.popen.pid, signal.SIGKILL)
            else:
                self.interrupt(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait()
        if not self._log.closed:
            self._log.close()
        return self.popen.returncode
