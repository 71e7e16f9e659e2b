#include "neighbor_grid.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace sphfx {

namespace {
constexpr float kCellInflation = 1.0f + 1e-5f;
constexpr std::size_t kGrain = 4096;
}

double NeighborGrid::cellCountFor(const Box3& d, float cellSize) {
    double c = 1;
    for (int a = 0; a < 3; ++a)
        c *= std::max(1.0, std::ceil(double(d.max[a] - d.min[a]) / (cellSize * kCellInflation)));
    return c;
}

NeighborGrid::NeighborGrid(const Box3& domain, float cellSize) {
    if (!(cellSize > 0.f) || !std::isfinite(cellSize))
        throw std::invalid_argument("NeighborGrid: cell size must be positive and finite");
    cell_ = cellSize * kCellInflation;
    invCell_ = 1.0f / cell_;
    const double cells = cellCountFor(domain, cellSize);
    if (cells > 4.0e9)
        throw std::invalid_argument("NeighborGrid: domain needs " + std::to_string(cells) +
                                    " cells of the kernel radius; more than 2^32");
    for (int a = 0; a < 3; ++a) {
        origin_[a] = domain.min[a];
        dims_[a] = int(std::max(1.0, std::ceil(double(domain.max[a] - domain.min[a]) / cell_)));
    }
    cellStart_.assign(cellCount() + 1, 0);
}

uint32_t NeighborGrid::keyOf(float x, float y, float z) const {
    const float p[3] = {x, y, z};
    uint32_t c[3];
    for (int a = 0; a < 3; ++a) {
        float f = std::floor((p[a] - origin_[a]) * invCell_);
        // NaN compares false both ways and ends up in cell 0: the solver
        // reports non-finite state itself, the grid must just not crash.
        if (!(f > 0.f)) f = 0.f;
        const float hi = float(dims_[a] - 1);
        if (f > hi) f = hi;
        c[a] = uint32_t(f);
    }
    return (c[2] * uint32_t(dims_[1]) + c[1]) * uint32_t(dims_[0]) + c[0];
}

void NeighborGrid::build(const float* x, const float* y, const float* z, std::size_t n) {
    keys_.resize(n);
    perm_.resize(n);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kGrain), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) keys_[i] = keyOf(x[i], y[i], z[i]);
    });
    // Stable counting sort. After the prefix sum S[k] is the start of cell k;
    // the scatter advances S[k] to the end of cell k (= start of k+1), so one
    // shift right restores the starts without a second cell-sized array.
    std::vector<uint32_t>& S = cellStart_;
    std::fill(S.begin(), S.end(), 0u);
    for (std::size_t i = 0; i < n; ++i) ++S[keys_[i] + 1];
    for (std::size_t c = 1; c < S.size(); ++c) S[c] += S[c - 1];
    for (std::size_t i = 0; i < n; ++i) perm_[S[keys_[i]]++] = uint32_t(i);
    std::copy_backward(S.begin(), S.end() - 1, S.end());
    S[0] = 0;
}

std::size_t NeighborGrid::bytesHeld() const {
    return (keys_.capacity() + perm_.capacity() + cellStart_.capacity()) * sizeof(uint32_t);
}

template <class T>
void applyPermutation(std::vector<T>& a, const std::vector<uint32_t>& perm, std::vector<T>& scratch) {
    const std::size_t n = perm.size();
    scratch.resize(n);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kGrain), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) scratch[i] = a[perm[i]];
    });
    a.swap(scratch);
}

template void applyPermutation<float>(std::vector<float>&, const std::vector<uint32_t>&, std::vector<float>&);
template void applyPermutation<uint32_t>(std::vector<uint32_t>&, const std::vector<uint32_t>&, std::vector<uint32_t>&);
template void applyPermutation<uint8_t>(std::vector<uint8_t>&, const std::vector<uint32_t>&, std::vector<uint8_t>&);
template void applyPermutation<uint16_t>(std::vector<uint16_t>&, const std::vector<uint32_t>&, std::vector<uint16_t>&);

} // namespace sphfx
