# A wave tank: a paddle (configs/geometry/cube.obj scaled to a 4 cm board)
# pushes 15 cm into a 2 m flume 20 cm deep and back, over 1 s; the wave
# runs up a 1:2 beach (configs/geometry/beach.obj), breaks and washes back.
# Incompressible solver; 22,100 particles at 1.5 cm (the 10,400 the box
# fills inside the beach are removed at the start: check warns). 73 frames:
# ~50 s for `sphfx run` on 2 cores.
# Y is up (Houdini's convention). SI units throughout.
frames: 1-73          # frame 1 = t 0 (initial state); 3 s at 24 fps
fps: 24
output: ../out/wave_tank   # relative to this file
domain:
  min: [0, 0, 0]
  max: [2, 0.6, 0.3]
particle_spacing: 0.015
solver:
  method: dfsph
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s
    sources:
      - box: {min: [0.12, 0, 0], max: [2, 0.2, 0.3]}
colliders:
  - name: paddle
    mesh: geometry/cube.obj
    transform: {scale: [0.04, 0.5, 0.3], translate: [0.06, 0.25, 0.15]}
    motion:                 # metres, linear between keys
      translate: [{frame: 1, value: [0, 0, 0]}, {frame: 13, value: [0.15, 0, 0]}, {frame: 25, value: [0, 0, 0]}]
  - name: beach
    mesh: geometry/beach.obj
surface:
  voxel_size: 0.0075        # half the spacing
outputs:
  particles: cache/particles.$F4.vdb
  mesh: surface/surface.$F4.obj
