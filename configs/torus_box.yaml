# The seed paper's Figure 6: water falls onto a torus inside a box
# (~30,000 particles). The torus is configs/geometry/torus.obj (R = 0.25 m,
# r = 0.08 m, made by scripts/make_torus_obj.py), tilted 15 degrees and
# lifted into the box; it is a collider, so its level set is built once
# (OpenVDB) and the water splashes over and through its hole.
# Y is up (Houdini's convention). SI units throughout.
frames: 1-72          # frame 1 = t 0 (initial state); 3 s at 24 fps
fps: 24
output: ../out/torus_box   # relative to this file
domain:
  min: [0.0, 0.0, 0.0]
  max: [1.0, 1.0, 1.0]
gravity: [0, -9.81, 0]
particle_spacing: 0.0135
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s
    stiffness: 1500         # m^2/s^2: sound speed 39 m/s, ~10x the impact speed (3.4 m/s)
    sources:
      - box: {min: [0.25, 0.55, 0.25], max: [0.75, 0.85, 0.75]}
colliders:
  - name: torus
    mesh: geometry/torus.obj
    transform:
      rotate: [15, 0, 0]      # degrees, X then Y then Z
      translate: [0.5, 0.3, 0.5]
    restitution: 0.0        # the paper's collision strength: normal velocity kept on impact
    friction: 0.1
solver:                     # cfl: the method's default (0.4 wcsph, 0.1 dfsph)
  max_substeps: 5000
surface:
  voxel_size: 0.00675       # half the spacing
outputs:
  particles: cache/particles.$F4.vdb
  mesh: surface/surface.$F4.obj
  volume: surface/surface.$F4.vdb
