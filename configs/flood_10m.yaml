# The ten-million-particle shot (issue 12): a flood wave at building scale.
# A water column 4 m wide, 8 m tall and 4 m deep is released against the back
# wall (x = 0) of a tank 16 m long, 10 m tall and 4 m deep: a 3D dam break,
# the kind of shot a crowd of sandbags or a street is dropped into.
# 10,000,000 particles at 2.33 cm spacing (171 x 343 x 171).
#   build/sphfx check configs/flood_10m.yaml
#   build/sphfx run configs/flood_10m.yaml --frames 1-3
# or scripts/shot_10m, which runs both and prints each stage's peak memory.
# Y is up. SI units.
frames: 1-48          # frame 1 = t 0 (the column at rest); 2 s at 24 fps
fps: 24
output: ../out/flood_10m   # relative to this file
domain:
  min: [0.0, 0.0, 0.0]
  max: [16.0, 10.0, 4.0]
gravity: [0, -9.81, 0]
particle_spacing: 0.0233
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s (water)
    # Sound speed 125 m/s, 10x the surge speed sqrt(2 g H) = 12.5 m/s of an
    # 8 m column (the dam_break.yaml rule): about 1 % compression.
    stiffness: 15700        # m^2/s^2
    sources:
      - box: {min: [0, 0, 0], max: [4.0, 8.0, 4.0]}
solver:
  cfl: 0.4
  max_substeps: 2000
surface:
  voxel_size: 0.017475      # 0.75 spacings, the surfacing benchmark's resolution
outputs:
  particles: cache/particles.$F4.vdb
  log: logs/sim.jsonl
