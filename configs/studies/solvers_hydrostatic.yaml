# Hydrostatic column (12 cm deep) at rest with both solvers: pressure
# against rho0 g d by layer (lower half) and density error; WCSPH over
# stiffness, DFSPH over its time step, at two resolutions.
name: solvers_hydrostatic
scene: hydrostatic
base: ../dam_break.yaml
set: [solver.max_substeps=1000000]
vary:
  - particle_spacing: [0.008, 0.006]
    solver.method: [wcsph]
    fluids.water.stiffness: [400, 1600]
  - particle_spacing: [0.008, 0.006]
    solver.method: [dfsph]
    solver.cfl: [0.1, 0.2]
output: ../../out/studies/solvers_hydrostatic
