// sim/comm.h between threads of one process (tests only): N "ranks" run a
// solver each in their own thread and meet at a barrier for every
// collective call, so the split over ranks runs under the sanitizers and
// without an MPI launcher. A rank that throws leaves the others waiting:
// tests keep every rank on the same path.
#pragma once

#include "comm.h"

#include <algorithm>
#include <barrier>
#include <functional>
#include <memory>
#include <thread>
#include <vector>

namespace sphfx::test {

class ThreadWorld {
public:
    explicit ThreadWorld(int ranks)
        : n_(ranks), bar_(ranks), box_(std::size_t(ranks), std::vector<Bytes>(std::size_t(ranks))),
          vals_(std::size_t(ranks)), vecs_(std::size_t(ranks)) {}
    int size() const { return n_; }

private:
    friend class ThreadComm;
    int n_;
    std::barrier<> bar_;
    std::vector<std::vector<Bytes>> box_;  // box_[to][from]
    std::vector<double> vals_;
    std::vector<std::vector<int64_t>> vecs_;
};

class ThreadComm final : public Comm {
public:
    ThreadComm(ThreadWorld& w, int rank) : w_(w), r_(rank) {}
    int rank() const override { return r_; }
    int size() const override { return w_.n_; }
    double maxAll(double v) override {
        w_.vals_[std::size_t(r_)] = v;
        w_.bar_.arrive_and_wait();
        const double m = *std::max_element(w_.vals_.begin(), w_.vals_.end());
        w_.bar_.arrive_and_wait();
        return m;
    }
    void sumAll(std::vector<int64_t>& v) override {
        w_.vecs_[std::size_t(r_)] = v;
        w_.bar_.arrive_and_wait();
        std::vector<int64_t> s(v.size(), 0);
        for (const auto& x : w_.vecs_)
            for (std::size_t k = 0; k < s.size(); ++k) s[k] += x[k];
        w_.bar_.arrive_and_wait();
        v = std::move(s);
    }
    std::vector<Bytes> allToAll(std::vector<Bytes> send) override {
        for (int t = 0; t < w_.n_; ++t) w_.box_[std::size_t(t)][std::size_t(r_)] = std::move(send[std::size_t(t)]);
        w_.bar_.arrive_and_wait();
        std::vector<Bytes> recv(std::size_t(w_.n_));
        for (int f = 0; f < w_.n_; ++f) recv[std::size_t(f)] = std::move(w_.box_[std::size_t(r_)][std::size_t(f)]);
        w_.bar_.arrive_and_wait();
        return recv;
    }
    std::vector<Bytes> gatherToRoot(Bytes mine) override {
        w_.box_[0][std::size_t(r_)] = std::move(mine);
        w_.bar_.arrive_and_wait();
        std::vector<Bytes> all;
        if (r_ == 0)
            for (int f = 0; f < w_.n_; ++f) all.push_back(std::move(w_.box_[0][std::size_t(f)]));
        w_.bar_.arrive_and_wait();
        return all;
    }

private:
    ThreadWorld& w_;
    int r_;
};

/// Run body(comm) on `ranks` threads, one ThreadComm each; joins them all.
inline void runRanks(int ranks, const std::function<void(Comm&)>& body) {
    ThreadWorld world(ranks);
    std::vector<std::thread> t;
    for (int r = 0; r < ranks; ++r)
        t.emplace_back([&, r] {
            ThreadComm c(world, r);
            body(c);
        });
    for (auto& x : t) x.join();
}

} // namespace sphfx::test
