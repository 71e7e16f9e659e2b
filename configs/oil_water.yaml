# Oil poured into water (two fluids, DFSPH): a 3 cm disc of oil at 1.5 m/s
# above a 10 cm pool, with a no-slip floor. With several fluids the
# surfacing writes a mesh and a volume per fluid, the fluid's name before
# the frame number (surface/surface.water.0001.obj, surface.oil.0001.obj;
# surface.separate_fluids: false for one surface of all), and the preview
# draws each in its own colour. ~18,000-20,000 particles, 24 frames in
# ~20 s on 2 cores. Y is up (Houdini's convention). SI units throughout.
frames: 1-24          # frame 1 = t 0 (initial state); 1 s at 24 fps
fps: 24
output: ../out/oil_water   # relative to this file
domain:
  min: [0, 0, 0]
  max: [0.6, 0.5, 0.3]
  no_slip: [y-]
particle_spacing: 0.01
solver:
  method: dfsph
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s
    sources:
      - box: {min: [0, 0, 0], max: [0.6, 0.1, 0.3]}
  - name: oil
    rest_density: 800
    viscosity: 0.05
    emitters:
      # the disc's 29 lattice points hold 29 x 1.5 / 0.01 = 4,350/s at 1.5 m/s
      # (check warns above that); it stops at frame 12
      - {shape: disc, center: [0.3, 0.4, 0.15], normal: [0, -1, 0], radius: 0.03, rate: 4300, velocity: [0, -1.5, 0], end_frame: 12}
