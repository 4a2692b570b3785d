# The one shared controller: steer along +x toward the x-axis; legs walk an alternating gait
# and steer by stride; wheels drive and steer by differential speed.
name: scripted
gait_frequency: 1.2
stride_amplitude: 0.35
lift_height: 0.12
wheel_speed: 9.0
