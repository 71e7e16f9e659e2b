# Hydrostatic column (12 cm deep) at rest: pressure against rho0 g d and
# density error, over resolution, stiffness and kernel radius.
name: hydrostatic
scene: hydrostatic
base: ../dam_break.yaml
set: [solver.max_substeps=1000000]
vary:
  particle_spacing: [0.008, 0.006, 0.004]
  fluids.water.stiffness: [100, 400, 1600]
  solver.kernel_ratio: [1.5, 2]
output: ../../out/studies/hydrostatic
