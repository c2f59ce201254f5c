# Paper §5, second experiment (Table 2): a light cable lying on a structured floor,
# followed at 0.7 m/s with horizontal corrections only. The cable deviates from the
# nominal (the reference circle) by about 95 mm mean and 157 mm max, as in the paper.
name: cable
description: light cable on the textured floor, horizontal corrections (Table 2)
method: predictive-ff
sensor: rendered
reference_path:
  speed_m_s: 0.7
workpiece:
  kind: cable
  lines: [centre]
  # Radial deviation: -0.13 sin(phi/2 + 75°) - 0.05 sin(phi + 150°); zero at the start.
  bend_amplitudes_m: [-0.13, -0.05]
  bend_harmonics: [0.5, 1.0]
  bend_phases_deg: [75.0, 150.0]
planner:
  evaluate_vertical: false
