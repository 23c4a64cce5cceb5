# mecanum_msgs/msg/FleetEvent: what the coordinator of a live fleet (`mecanum ros2 fleet`) decided or
# learnt, on <namespace>/fleet/events (reliable, keep-last 100). Times on the fleet's simulation clock.
#
# kind     robot                      event                        others                    value (s)
# held     the robot held at a gate   the gate (a graph label)     the robots it waits for   0
# released the robot let go           the gate                     the robots it waited for  the time held
# delay    the robot predicting       its next dependency          (empty)                   the predicted delay
# swap     the robot that went first  the zone                     the robot it went ahead of the predicted gain
# lost     the robot lost             "lost"                       the robots held by it then 0
# rejoined the robot back (restarted)  "lost"                       (empty)                   0
builtin_interfaces/Time stamp
string kind
string robot
string event
string[] others
float64 value
