# Dam break (a = 5 cm column, n^2 = 2) against Martin & Moyce (1952) with
# both solvers on one Pareto plot: WCSPH over stiffness, DFSPH over its
# time step and stopping rule, each at three resolutions (a grid per
# method: each varies its own keys).
name: solvers_dam_break
scene: dam_break
base: ../dam_break.yaml
set: [solver.max_substeps=1000000]
vary:
  - particle_spacing: [0.005, 0.0035, 0.0025]
    solver.method: [wcsph]
    fluids.water.stiffness: [100, 400, 1600]
  - particle_spacing: [0.005, 0.0035, 0.0025]
    solver.method: [dfsph]
    solver.cfl: [0.1, 0.2]
    solver.max_density_error: [0.001, 0.0005]
output: ../../out/studies/solvers_dam_break
