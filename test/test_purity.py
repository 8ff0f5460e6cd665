"""The control math is pure: importing it never imports rclpy."""

import subprocess
import sys

PURE_MODULES = [
    'puma_osc.robot', 'puma_osc.model', 'puma_osc.opspace', 'puma_osc.errors',
    'puma_osc.control.sliding', 'puma_osc.control.pd', 'puma_osc.control.filters',
    'puma_osc.control.gains', 'sim_bridge.plant',
]


def test_math_modules_import_no_rclpy():
    """Importing every pure math module leaves rclpy (and any ROS message package) unloaded."""
    code = ('import sys\n'
            f'for name in {PURE_MODULES!r}:\n'
            '    __import__(name)\n'
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs')]\n"
            'print(bad)\n'
            'sys.exit(1 if bad else 0)\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
