# The paper's mirrored port pairs with a fourth module, the wheel-leg (h: a leg whose ankle
# carries a driven wheel). Front and back must be occupied: 3 x 4 x 3 = 36 valid designs.
name: wheel_leg_symmetric
modules: [l, w, h, n]
module_kinds: {l: leg, w: wheel, h: wheel_leg, n: none}
empty_module: n
slots:
  - {name: front, mounts: [front_left, front_right]}
  - {name: middle, mounts: [middle_left, middle_right]}
  - {name: back, mounts: [back_left, back_right]}
required: [front, back]
