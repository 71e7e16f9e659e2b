/// @file mpi_comm.h
/// @brief sim/comm.h on OpenMPI, for `sphfx sim` started by `mpirun -n N` or
/// `srun --mpi=pmix -n N`. Without an MPI launcher in the environment MPI is
/// never initialised and sphfx runs as one process.
#pragma once

#include "comm.h"

#include <memory>

namespace sphfx {

/// The environment of an MPI launcher (mpirun's OMPI_COMM_WORLD_SIZE, a
/// PMIx server's PMIX_RANK) names this process as one of several ranks.
bool launchedByMpi();

/// Initialise MPI and return the world's ranks. Call once, from main.
std::unique_ptr<Comm> startMpi(int& argc, char**& argv);
/// MPI_Finalize (every rank, after the last collective call).
void finishMpi();
/// Stop every rank with `code` (one rank failed alone: the others would
/// wait for it forever).
[[noreturn]] void abortMpi(int code);

} // namespace sphfx
