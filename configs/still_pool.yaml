# A still pool, then a stream pours into it from frame 13 (DFSPH, ~12,500
# particles in the pool, +2,500 per second from the disc). The pool is
# pre-rolled 3 s before frame 1 (solver.preroll): a filled lattice is flat
# for ~0.8 s, then its surface layers re-pack and the whole pool mottles
# (5-6 mm bumps at 1.2-1.5 s, README, Scenes: Pre-roll); pre-rolled, that
# has happened before the shot and every frame has the same settled surface.
# Y is up (Houdini's convention). SI units throughout.
frames: 1-48          # 2 s at 24 fps; frame 1 = t 0, the end of the pre-roll
fps: 24
output: ../out/still_pool   # relative to this file
domain:
  min: [0.0, 0.0, 0.0]
  max: [1.0, 0.6, 1.0]
particle_spacing: 0.02
solver:
  method: dfsph
  preroll: 3                # seconds simulated before frame 1
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s
    sources:
      - box: {min: [0, 0, 0], max: [1, 0.1, 1]}   # the pool, 10 cm deep
    emitters:
      # what an 8 cm disc holds at 1 m/s and this spacing (pi 0.08^2 / 0.02^3)
      - {shape: disc, center: [0.5, 0.5, 0.5], normal: [0, -1, 0], radius: 0.08, rate: 2500,
         velocity: [0, -1, 0], start_frame: 13}
surface:
  voxel_size: 0.01          # half the spacing
preview:
  camera: {position: [0.5, 0.75, 1.95], target: [0.5, 0.05, 0.5], fov: 40}
outputs:
  particles: cache/particles.$F4.vdb
  mesh: surface/surface.$F4.obj
