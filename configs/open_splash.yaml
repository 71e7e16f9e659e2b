# A ball of water and a jet in a large open domain (50 x 20 x 50 m; the
# side faces are open: fluid that crosses them is removed). The neighbour
# grid stores only cells that hold particles, so the domain's size costs
# nothing; the preview's default camera frames what the shot puts in the
# domain, not the whole 50 m (README, Previews). 65,000-85,000 particles,
# 24 frames: simulation ~100 s on 2 cores (from the ball's impact on, spray
# at 30 m/s makes the steps short).
# Y is up (Houdini's convention). SI units throughout.
frames: 1-24          # frame 1 = t 0 (initial state); 1 s at 24 fps
fps: 24
output: ../out/open_splash   # relative to this file
domain:
  min: [-25, 0, -25]
  max: [25, 20, 25]
  open: [x-, x+, z-, z+]
particle_spacing: 0.02
solver:
  method: dfsph
fluids:
  - name: water
    rest_density: 1000      # kg/m^3
    viscosity: 0.001        # Pa s
    sources:
      - sphere: {center: [0, 3, 0], radius: 0.5}
    emitters:
      # a 10 cm jet at 5 m/s along x, each particle living 2 s: 20,000
      # particles/s is what the disc holds at this spacing (check prints the
      # stream's spacing)
      - {shape: disc, center: [0, 5, 0], normal: [1, 0, 0], radius: 0.1, rate: 20000, velocity: [5, 0, 0], lifetime: 2}
surface:
  voxel_size: 0.01          # half the spacing
