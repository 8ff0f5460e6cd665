"""QoS profiles, chosen per topic on purpose (see the README's interface table).

* ``/joint_states``, ``/joint_torques``: RELIABLE, KEEP_LAST 100, VOLATILE. Lockstep must not
  lose a sample or a command (a lost one would stall the loop), and the recorder must get
  every one. A reliable writer repairs a lost sample only while it still holds it: with 10, a
  recorder starved for more than 10 samples (18 ms of a 540 ticks/s lockstep loop, 10 ms at
  1 kHz) lost them for good; seen on one loaded host (19 of 340 joint states) and across
  a link. 100 is 0.1 s at 1 kHz. The servo's reader keeps the newest state only
  (``NEWEST_STATE``, KEEP_LAST 1): a servo that fell behind must act on the present, not
  work through a queue of states that are already old (each answered 0.1 s late at worst);
  lockstep is not affected, since the sim publishes the next tick only after the answer.
* ``/osc/dynamics``, ``/clock``: RELIABLE, KEEP_LAST 100 likewise: the servo needs every
  evaluation in lockstep, the recorder every one of both.
* ``/osc/state``: RELIABLE, KEEP_LAST 100: every tick is wanted by the recorder and analysis.
* ``/osc/goal``, ``/osc/goal_status``: RELIABLE, KEEP_LAST 10, VOLATILE readers: they take
  ``ros2 topic pub --once`` (reliable, volatile) and a servo started later gets no old goal.
  Our goal tools write TRANSIENT_LOCAL (``GOAL_WRITER``, last 10): the two sides of DDS
  discovery complete separately, and a volatile reader whose side completes after a sample
  was sent drops it (seen here: a recorder matched a goal tool's writer 1.5 s after the writer
  had matched it). A transient-local reader gets the writer's history when it matches:
  ``record`` reads /osc/goal with one reader of each durability.
* ``/robot_description``: RELIABLE, KEEP_LAST 1, TRANSIENT_LOCAL: late joiners (RViz,
  robot_state_publisher) get the URDF.
* ``/clock``: RELIABLE (compatible with the best-effort clock subscription of ROS time
  sources).
* ``/osc/obstacles``: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 10 on the writer (a sim or servo
  started later still gets the obstacles in force: publishers send whole sets), RELIABLE
  TRANSIENT_LOCAL readers of depth 100 (``OBSTACLES_READER``); RViz's volatile reader matches.
* ``/sim/clearance``: RELIABLE, KEEP_LAST 100, like ``/osc/state`` (every sample is wanted).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _reliable(depth: int, durability=DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


STREAM_DEPTH = 100
JOINT_STATES = _reliable(STREAM_DEPTH)
JOINT_TORQUES = _reliable(STREAM_DEPTH)
DYNAMICS = _reliable(STREAM_DEPTH)
STATE = _reliable(100)
NEWEST = _reliable(1)  # a reader that wants the newest sample only (polled, not spun)
NEWEST_STATE = _reliable(1)  # the servo's /joint_states: it acts on the newest state only
GOAL = _reliable(10)
GOAL_WRITER = _reliable(10, DurabilityPolicy.TRANSIENT_LOCAL)
GOAL_STATUS = _reliable(10)
ROBOT_DESCRIPTION = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK = _reliable(STREAM_DEPTH)
SIM_STATS = _reliable(10)
OBSTACLES = _reliable(10, DurabilityPolicy.TRANSIENT_LOCAL)
OBSTACLES_READER = _reliable(100, DurabilityPolicy.TRANSIENT_LOCAL)
CLEARANCE = _reliable(STREAM_DEPTH)
