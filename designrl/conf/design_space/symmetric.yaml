# The paper's space: mirrored port pairs, filled front to back; front and back must be occupied.
# 3 slots x 3 modules = 27 designs, 12 of them valid.
name: symmetric
modules: [l, w, n]
module_kinds: {l: leg, w: wheel, n: none}
empty_module: n
slots:
  - {name: front, mounts: [front_left, front_right]}
  - {name: middle, mounts: [middle_left, middle_right]}
  - {name: back, mounts: [back_left, back_right]}
required: [front, back]
