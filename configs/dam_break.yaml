# Martin & Moyce (1952) dam break, n^2 = 2: a water column of width a = 0.1 m
# and height 2a = 0.2 m against the back wall (x = 0) of a tank 0.6 m long
# (the front travels 5 column widths before it reaches the far wall).
# The tank is a thin slab in z (7 particle layers) because the experiment is
# two-dimensional: the column spans the tank's width.
# Y is up (Houdini's convention). SI units throughout.
frames: 1-31          # frame 1 = t 0 (initial state); 1 s at 30 fps
fps: 30
output: ../out/dam_break   # relative to this file
domain:
  min: [0.0, 0.0, 0.0]
  max: [0.6, 0.4, 0.021]
gravity: [0, -9.81, 0]
particle_spacing: 0.003
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s (water)
    stiffness: 400          # m^2/s^2: sound speed 20 m/s, ~10x the surge speed
    sources:
      - box: {min: [0, 0, 0], max: [0.099, 0.198, 0.021]}
solver:
  # method: dfsph      # the incompressible solver (then no stiffness: README)
  max_substeps: 2000
outputs:
  particles: cache/particles.$F4.vdb
  log: logs/sim.jsonl
