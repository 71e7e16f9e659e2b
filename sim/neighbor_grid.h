/// @file neighbor_grid.h
/// @brief Uniform-grid neighbour search (seed paper, section 3.6): cells of
/// edge = kernel radius over the domain box, particles counting-sorted by
/// cell so that a particle's neighbours lie in 9 contiguous index ranges
/// (3 x-adjacent cells are adjacent in memory because x varies fastest).
///
/// In: positions (any order, may lie outside the domain). Out: a stable
/// permutation new->old and per-cell start offsets for the sorted order.
/// Particles outside the box are clamped into the boundary cells; clamping is
/// monotone and never moves two cells further apart, so no pair within h is
/// ever missed.
#pragma once

#include "particles.h"

#include <cstdint>
#include <vector>

namespace sphfx {

class NeighborGrid {
public:
    /// @param cellSize  kernel radius h [m]; the grid uses h*(1+1e-5) so that
    ///                  float rounding of a pair at exactly r = h cannot put
    ///                  it two cells apart (W(h) = 0 anyway).
    NeighborGrid(const Box3& domain, float cellSize);

    /// Compute cell keys and a stable counting-sort permutation.
    /// After the call, `perm()[i]` is the old index of the particle that
    /// belongs at sorted position i and `cellStart()` describes the sorted
    /// order; a sorted particle's cell is `keyOf` its (unchanged) position.
    /// The caller applies the permutation.
    void build(const float* x, const float* y, const float* z, std::size_t n);

    const std::vector<uint32_t>& perm() const { return perm_; }
    const std::vector<uint32_t>& cellStart() const { return cellStart_; }

    int dim(int axis) const { return dims_[axis]; }
    std::size_t cellCount() const { return std::size_t(dims_[0]) * dims_[1] * dims_[2]; }
    float cellSize() const { return cell_; }

    uint32_t keyOf(float x, float y, float z) const;
    /// World-space box of a cell.
    void cellBounds(uint32_t key, float lo[3], float hi[3]) const {
        const uint32_t c[3] = {key % uint32_t(dims_[0]), (key / uint32_t(dims_[0])) % uint32_t(dims_[1]),
                               key / (uint32_t(dims_[0]) * uint32_t(dims_[1]))};
        for (int a = 0; a < 3; ++a) {
            lo[a] = origin_[a] + float(c[a]) * cell_;
            hi[a] = lo[a] + cell_;
        }
    }

    /// Calls f(begin, end) for each of the (up to) 9 contiguous sorted-index
    /// ranges covering the 27 cells around the cell `key`.
    template <class F>
    void forEachNeighborRange(uint32_t key, F&& f) const {
        const int nx = dims_[0], ny = dims_[1], nz = dims_[2];
        const int cx = int(key % uint32_t(nx));
        const int cy = int((key / uint32_t(nx)) % uint32_t(ny));
        const int cz = int(key / (uint32_t(nx) * uint32_t(ny)));
        const int x0 = cx > 0 ? cx - 1 : 0;
        const int x1 = cx + 1 < nx ? cx + 1 : nx - 1;
        for (int z = cz - 1; z <= cz + 1; ++z) {
            if (z < 0 || z >= nz) continue;
            for (int y = cy - 1; y <= cy + 1; ++y) {
                if (y < 0 || y >= ny) continue;
                const uint32_t row = (uint32_t(z) * uint32_t(ny) + uint32_t(y)) * uint32_t(nx);
                const uint32_t b = cellStart_[row + uint32_t(x0)];
                const uint32_t e = cellStart_[row + uint32_t(x1) + 1];
                if (b < e) f(b, e);
            }
        }
    }

    /// Bytes held per particle and in total (for memory estimates).
    std::size_t bytesHeld() const;
    /// Cells the grid would need for a domain and cell size (for `check`).
    static double cellCountFor(const Box3& domain, float cellSize);

private:
    float origin_[3];
    float invCell_;
    float cell_;
    int dims_[3];
    std::vector<uint32_t> keys_;       // keys in input order (scratch)
    std::vector<uint32_t> perm_;
    std::vector<uint32_t> cellStart_;  // size cellCount()+1
};

/// Apply a gather permutation in place: a[i] = old a[perm[i]], using `scratch`
/// (same element type, resized as needed) and swapping buffers.
template <class T>
void applyPermutation(std::vector<T>& a, const std::vector<uint32_t>& perm, std::vector<T>& scratch);

} // namespace sphfx
