# A 20 m/s jet fired into a 5 cm pool in a small box, with the incompressible
# solver: its splash comes back round the disc from frame 5 on, and the
# emitter stops adding particles where the fluid already fills their place
# (README, Scenes: Emitters). The run ends with a warning naming the emitter,
# the count and the frames (37 s on 2 cores; 8,000 particles at the
# start, ~21,000 at the end). For the 40 m/s jet of the README's table:
#   sphfx sim configs/jet_splash.yaml --frames 1-8 \
#     --set "fluids[0].emitters[0].velocity=[0,-40,0]" \
#     --set "fluids[0].emitters[0].rate=113080"
# Y is up (Houdini's convention). SI units throughout.
frames: 1-12          # frame 1 = t 0 (initial state); 0.46 s at 24 fps
fps: 24
output: ../out/jet_splash   # relative to this file
domain:
  min: [0, 0, 0]
  max: [0.4, 0.5, 0.4]
gravity: [0, -9.81, 0]
particle_spacing: 0.01
solver:
  method: dfsph             # cfl 0.1 and 0.05 % average compression by default
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s
    sources:
      - box: {min: [0, 0, 0], max: [0.4, 0.05, 0.4]}   # the pool
    emitters:
      # a 3 cm disc at 20 m/s: pi 0.03^2 x 20 / 0.01^3 = 56,549/s (its 29
      # lattice points hold 58,000/s)
      - {shape: disc, center: [0.2, 0.4, 0.2], normal: [0, -1, 0], radius: 0.03, rate: 56540, velocity: [0, -20, 0]}
surface:
  voxel_size: 0.005         # half the spacing
outputs:
  particles: cache/particles.$F4.vdb
  mesh: surface/surface.$F4.obj
