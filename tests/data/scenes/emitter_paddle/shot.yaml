# A small scene with every scene feature at once: a water box, a disc
# emitter with jitter and a lifetime, an open face, a keyframed collider
# (paddle.obj, a unit cube) and a vortex. Used by tests/pipeline/
# test_scene_shots.cpp and tests/mpi/mpi_ranks_test.sh.
frames: 1-10
fps: 60
domain: {min: [0, 0, 0], max: [0.12, 0.1, 0.04], open: [x+]}
output: out
particle_spacing: 0.004
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 300
    sources:
      - box: {min: [0, 0, 0], max: [0.04, 0.03, 0.04]}
    emitters:
      - {shape: disc, center: [0.02, 0.08, 0.02], normal: [0, -1, 0], radius: 0.01, rate: 4000,
         velocity: [0.5, -0.5, 0], jitter: 0.05, lifetime: 0.1, seed: 11}
colliders:
  - name: paddle
    mesh: paddle.obj
    transform: {scale: [0.01, 0.04, 0.03], translate: [0.06, 0.0, 0.005]}
    motion:
      translate: [{frame: 1, value: [0, 0, 0]}, {frame: 10, value: [-0.03, 0, 0]}]
forces:
  - {type: vortex, center: [0.06, 0, 0.02], axis: [0, 1, 0], strength: 2, radius: 0.03}
