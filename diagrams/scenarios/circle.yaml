# A circle of radius 2 m at 0.25 rad/s (0.5 m/s) with the heading along the tangent, in the
# paper's current and with the paper's fault.
name: circle
description: "Circle, radius 2 m, 0.25 rad/s, tangent heading; paper current and Eq. 41 fault"
path:
  kind: circle
  circle: {radius: 2.0, angular_rate: 0.25, centre: [0.0, 0.0], initial_angle: 0.0, heading_mode: tangent}
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
