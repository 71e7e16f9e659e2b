# Dam break (a = 5 cm column, n^2 = 2) against Martin & Moyce (1952):
# resolution, stiffness (sound speed) and time step.
name: dam_break
scene: dam_break
base: ../dam_break.yaml
set: [solver.max_substeps=1000000]
vary:
  particle_spacing: [0.005, 0.0035, 0.0025, 0.00167]
  fluids.water.stiffness: [100, 400, 1600]
  solver.cfl: [0.4, 0.8]
output: ../../out/studies/dam_break
