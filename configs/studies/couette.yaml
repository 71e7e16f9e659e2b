# Viscosity against the analytic Couette start-up flow (validation.h):
# resolution and kernel radius. Water made syrupy (mu = 1 Pa s, nu = 1e-3
# m^2/s) so the gap of 2 cm diffuses in 0.4 s; the wall slides at 2 cm/s.
name: couette
scene: couette
base: ../dam_break.yaml
set: [fluids.water.viscosity=1, fluids.water.stiffness=1, solver.max_substeps=1000000]
vary:
  particle_spacing: [0.002, 0.001, 0.0005]
  solver.kernel_ratio: [1.5, 2, 3]
output: ../../out/studies/couette
