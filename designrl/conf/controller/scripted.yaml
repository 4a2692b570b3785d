# The one shared controller: steer along +x toward the x-axis; legs walk an alternating gait
# and steer by stride; wheels drive and steer by differential speed.
name: scripted
gait_frequency: 1.25
duty_factor: 0.5
stride_amplitude: 0.45
stance_radius: 0.30
stance_depth: 0.23
lift_height: 0.20
leg_splay: 0.5
wheel_speed: 14.0
