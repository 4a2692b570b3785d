# Left and right chosen independently (the paper's "144 designs"): each side needs its
# front and back ports occupied, 12 x 12 = 144 valid designs. Letters: left side, then right.
name: asymmetric
modules: [l, w, n]
module_kinds: {l: leg, w: wheel, n: none}
empty_module: n
slots:
  - {name: front_left, mounts: [front_left]}
  - {name: middle_left, mounts: [middle_left]}
  - {name: back_left, mounts: [back_left]}
  - {name: front_right, mounts: [front_right]}
  - {name: middle_right, mounts: [middle_right]}
  - {name: back_right, mounts: [back_right]}
required: [front_left, back_left, front_right, back_right]
