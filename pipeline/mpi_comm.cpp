#include "mpi_comm.h"

#include <mpi.h>

#include <fmt/format.h>

#include <climits>
#include <cstdlib>
#include <stdexcept>

namespace sphfx {

namespace {

void check(int rc, const char* what) {
    if (rc != MPI_SUCCESS) throw std::runtime_error(fmt::format("MPI: {} failed (error {})", what, rc));
}

int intCount(std::size_t n) {
    if (n > std::size_t(INT_MAX)) throw std::runtime_error(fmt::format("MPI: a message of {} bytes, over 2 GiB", n));
    return int(n);
}

class MpiComm final : public Comm {
public:
    MpiComm() {
        MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
        MPI_Comm_size(MPI_COMM_WORLD, &size_);
    }
    int rank() const override { return rank_; }
    int size() const override { return size_; }

    double maxAll(double v) override {
        double r = 0;
        check(MPI_Allreduce(&v, &r, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD), "Allreduce(max)");
        return r;
    }

    void sumAll(std::vector<int64_t>& v) override {
        check(MPI_Allreduce(MPI_IN_PLACE, v.data(), intCount(v.size()), MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD),
              "Allreduce(sum)");
    }

    std::vector<Bytes> allToAll(std::vector<Bytes> send) override {
        if (int(send.size()) != size_) throw std::logic_error("allToAll: one buffer per rank");
        std::vector<int64_t> out(static_cast<std::size_t>(size_)), in(static_cast<std::size_t>(size_));
        for (int r = 0; r < size_; ++r) out[std::size_t(r)] = int64_t(r == rank_ ? 0 : send[std::size_t(r)].size());
        check(MPI_Alltoall(out.data(), 1, MPI_INT64_T, in.data(), 1, MPI_INT64_T, MPI_COMM_WORLD), "Alltoall");
        std::vector<Bytes> recv(static_cast<std::size_t>(size_));
        std::vector<MPI_Request> req;
        for (int r = 0; r < size_; ++r) {
            if (r == rank_ || in[std::size_t(r)] == 0) continue;
            recv[std::size_t(r)].resize(std::size_t(in[std::size_t(r)]));
            req.emplace_back();
            check(MPI_Irecv(recv[std::size_t(r)].data(), intCount(recv[std::size_t(r)].size()), MPI_BYTE, r, 7,
                            MPI_COMM_WORLD, &req.back()),
                  "Irecv");
        }
        for (int r = 0; r < size_; ++r) {
            if (r == rank_ || out[std::size_t(r)] == 0) continue;
            req.emplace_back();
            check(MPI_Isend(send[std::size_t(r)].data(), intCount(send[std::size_t(r)].size()), MPI_BYTE, r, 7,
                            MPI_COMM_WORLD, &req.back()),
                  "Isend");
        }
        check(MPI_Waitall(int(req.size()), req.data(), MPI_STATUSES_IGNORE), "Waitall");
        recv[std::size_t(rank_)] = std::move(send[std::size_t(rank_)]);
        return recv;
    }

    std::vector<Bytes> gatherToRoot(Bytes mine) override {
        const int64_t n = int64_t(mine.size());
        std::vector<int64_t> sizes(static_cast<std::size_t>(rank_ == 0 ? size_ : 0));
        check(MPI_Gather(&n, 1, MPI_INT64_T, sizes.data(), 1, MPI_INT64_T, 0, MPI_COMM_WORLD), "Gather");
        if (rank_ != 0) {
            if (n > 0) check(MPI_Send(mine.data(), intCount(mine.size()), MPI_BYTE, 0, 8, MPI_COMM_WORLD), "Send");
            return {};
        }
        std::vector<Bytes> all(static_cast<std::size_t>(size_));
        for (int r = 1; r < size_; ++r) {
            all[std::size_t(r)].resize(std::size_t(sizes[std::size_t(r)]));
            if (sizes[std::size_t(r)] > 0)
                check(MPI_Recv(all[std::size_t(r)].data(), intCount(all[std::size_t(r)].size()), MPI_BYTE, r, 8,
                               MPI_COMM_WORLD, MPI_STATUS_IGNORE),
                      "Recv");
        }
        all[0] = std::move(mine);
        return all;
    }

private:
    int rank_ = 0, size_ = 1;
};

} // namespace

bool launchedByMpi() {
    return std::getenv("OMPI_COMM_WORLD_SIZE") != nullptr || std::getenv("PMIX_RANK") != nullptr;
}

std::unique_ptr<Comm> startMpi(int& argc, char**& argv) {
    int provided = 0;
    // Only the calling thread talks to MPI (between TBB passes).
    check(MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided), "Init");
    return std::make_unique<MpiComm>();
}

void finishMpi() {
    int done = 0;
    MPI_Finalized(&done);
    if (!done) MPI_Finalize();
}

void abortMpi(int code) {
    MPI_Abort(MPI_COMM_WORLD, code);
    std::_Exit(code);
}

} // namespace sphfx
