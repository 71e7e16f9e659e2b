# Water poured from a disc emitter onto the side of the torus of
# torus_box.yaml (tilted 30 degrees, scaled 1.2), above
# a shallow pool, with the incompressible solver (~12,500 particles at the
# start, +2,500 per second; 24 frames simulated in ~9 s on 2 cores).
# Y is up (Houdini's convention). SI units throughout.
frames: 1-24          # frame 1 = t 0 (initial state); 1 s at 24 fps
fps: 24
output: ../out/pour_torus   # relative to this file
domain:
  min: [0.0, 0.0, 0.0]
  max: [1.0, 1.0, 1.0]
gravity: [0, -9.81, 0]
particle_spacing: 0.02
solver:
  method: dfsph             # cfl 0.1 and 0.05 % average compression by default
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s
    sources:
      - box: {min: [0, 0, 0], max: [1, 0.1, 1]}   # the pool
    emitters:
      # 2,500 particles/s at 1 m/s: what a 8 cm disc holds at this spacing
      # (pi 0.08^2 x 1 / 0.02^3 = 2,513/s; more is a warning from check)
      - {shape: disc, center: [0.8, 0.9, 0.5], normal: [0, -1, 0], radius: 0.08, rate: 2500, velocity: [0, -1, 0]}
colliders:
  - name: torus
    mesh: geometry/torus.obj
    transform: {rotate: [30, 0, 0], translate: [0.5, 0.45, 0.5], scale: 1.2}
surface:
  voxel_size: 0.01          # half the spacing
outputs:
  particles: cache/particles.$F4.vdb
  mesh: surface/surface.$F4.obj
