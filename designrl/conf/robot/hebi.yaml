# The modular kit, scaled after HEBI X-series hardware (hexagonal chassis, 3.4 kg with battery).
# Mounts: a hexagon of radius 0.176 m, each port pointing outward.
name: hebi
chassis:
  size: [0.30, 0.35, 0.08]
  mass: 3.4
  mounts:
    front_left: {x: 0.152, y: 0.088, yaw_deg: 30}
    middle_left: {x: 0.0, y: 0.176, yaw_deg: 90}
    back_left: {x: -0.152, y: 0.088, yaw_deg: 150}
    front_right: {x: 0.152, y: -0.088, yaw_deg: -30}
    middle_right: {x: 0.0, y: -0.176, yaw_deg: -90}
    back_right: {x: -0.152, y: -0.088, yaw_deg: -150}
leg:
  hip_offset: 0.09
  femur_length: 0.25
  tibia_length: 0.30
  foot_radius: 0.025
  foot_friction: 1.2
wheel:
  # Arm + radius = the legs' standing height (stance depth 0.23 + foot 0.025), so mixed
  # designs stand level. A 6 cm wheel rolls over low blocks but cannot climb a tall step;
  # the stiff pitch joint keeps the arm from folding back to ride up one.
  arm_length: 0.195
  wheel_radius: 0.06
  pitch_effort: 60.0
  wheel_width: 0.05
  friction: 1.0
  drive_max_velocity: 15.0
