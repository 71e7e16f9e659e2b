/// @file comm.h
/// @brief What a solver split over processes needs from the message layer,
/// and nothing more: its rank and the rank count, exact reductions, one
/// personalised all-to-all of byte buffers and a gather to rank 0. sim/
/// stays free of MPI; pipeline/mpi_comm.cpp implements this on OpenMPI.
///
/// Every reduction here is exact whatever the rank count (a maximum, or a
/// sum of integers), so anything that feeds the state through them is the
/// same for 1, 2 or N ranks (see ../shared/farm/MPI.md: float sums are not).
#pragma once

#include <cstdint>
#include <vector>

namespace sphfx {

using Bytes = std::vector<unsigned char>;

class Comm {
public:
    virtual ~Comm() = default;
    virtual int rank() const = 0;
    virtual int size() const = 0;
    /// The largest v over all ranks.
    virtual double maxAll(double v) = 0;
    /// Element-wise sums over all ranks, in place.
    virtual void sumAll(std::vector<int64_t>& v) = 0;
    /// send[r] goes to rank r (send.size() == size(), self included);
    /// returns what each rank sent here, indexed by sender.
    virtual std::vector<Bytes> allToAll(std::vector<Bytes> send) = 0;
    /// Rank 0 receives every rank's buffer, indexed by rank (its own
    /// included); the others get an empty list.
    virtual std::vector<Bytes> gatherToRoot(Bytes mine) = 0;
};

} // namespace sphfx
