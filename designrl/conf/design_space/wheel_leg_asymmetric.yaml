# Four modules (h: the wheel-leg) with left and right chosen independently. Each side needs
# its front and back ports occupied: 3^4 x 4^2 = 1296 valid designs. Letters: left side
# front to back, then right.
name: wheel_leg_asymmetric
modules: [l, w, h, n]
module_kinds: {l: leg, w: wheel, h: wheel_leg, n: none}
empty_module: n
slots:
  - {name: front_left, mounts: [front_left]}
  - {name: middle_left, mounts: [middle_left]}
  - {name: back_left, mounts: [back_left]}
  - {name: front_right, mounts: [front_right]}
  - {name: middle_right, mounts: [middle_right]}
  - {name: back_right, mounts: [back_right]}
required: [front_left, back_left, front_right, back_right]
