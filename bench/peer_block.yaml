# Issue 11's peer scene as a shot: a 1 m^3 block of water at spacing 1/39 m
# (39^3 = 59,319 particles) in the corner of a 4 x 3 x 1.5 m tank, 0.5 s
# from rest in 1/60 s frames; WCSPH at k = 20000 (`--set
# solver.method=dfsph` for DFSPH, which drops the stiffness with a warning).
# The same scene as `bench_solver --scene block`; a shot file so that a build
# older than that option runs it too (scripts/peer_reference).
frames: 1-31            # frame 1 = t 0; 30 frames of flow
fps: 60
output: ../build/peer   # relative to this file
domain:
  min: [0.0, 0.0, 0.0]
  max: [4.0, 3.0, 1.5]
gravity: [0, -9.81, 0]
particle_spacing: 0.025641026   # 1/39 m
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 20000
    sources:
      - box: {min: [0, 0, 0], max: [1, 1, 1]}
solver:
  max_substeps: 2000
outputs:
  particles: cache/particles.$F4.vdb
  log: logs/sim.jsonl
