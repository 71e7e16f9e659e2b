# A blade stirring a tank: a keyframed collider turning about a vertical
# axis through its centre, two turns in 2 s (tip speed 2.2 m/s), in a
# 1 x 0.6 x 1 m tank filled 0.3 m deep (36,564 particles at 2 cm). The blade
# is configs/geometry/cube.obj scaled to 0.7 x 0.4 x 0.04 m; the 936
# particles the box source fills inside it are removed at the start (check
# warns and the first frame's log counts them). 49 frames: ~30 s for
# `sphfx run` on 2 cores.
# Y is up (Houdini's convention). SI units throughout.
frames: 1-49          # frame 1 = t 0 (initial state); 2 s at 24 fps
fps: 24
output: ../out/stir   # relative to this file
domain:
  min: [0, 0, 0]
  max: [1, 0.6, 1]
particle_spacing: 0.02
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s
    stiffness: 900          # m^2/s^2: sound speed 30 m/s, over 10x the blade's tip
    sources:
      - box: {min: [0, 0, 0], max: [1, 0.3, 1]}
colliders:
  - name: blade
    mesh: geometry/cube.obj
    transform: {scale: [0.7, 0.4, 0.04], translate: [0.5, 0.25, 0.5]}
    motion:
      pivot: [0.5, 0.25, 0.5]          # the blade's centre
      rotate: [{frame: 1, value: [0, 0, 0]}, {frame: 49, value: [0, 720, 0]}]   # degrees, linear between keys
