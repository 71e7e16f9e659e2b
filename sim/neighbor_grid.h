/// @file neighbor_grid.h
/// @brief Uniform-grid neighbour search (seed paper, section 3.6) with
/// cells of edge = kernel radius, stored sparsely: only cells that hold a
/// point exist, so memory and time follow the points, not the domain's
/// volume (a splash in a 100 m tank costs what it costs in a 1 m one).
///
/// A cell's key is its linear index (z, y, x; x fastest) on the lattice of
/// cells over the domain box, 64-bit, at most 2^21 cells per axis. build()
/// sorts the points by key with a stable parallel counting sort over the
/// occupied cells (ranked in key order; an open-addressing table maps a key
/// to its rank), so a cell's points are contiguous and the cells of one
/// x-row of three are adjacent in memory: a point's neighbours lie in 9
/// contiguous index ranges, the same ranges (and order) as a dense grid
/// would give. The output depends only on the input, not the thread count.
///
/// In: positions (any order, may lie outside the domain). Out: a stable
/// permutation new->old and per-occupied-cell start offsets for the sorted
/// order. Points outside the box are clamped into the boundary cells;
/// clamping is monotone and never moves two cells further apart, so no pair
/// within h is ever missed.
#pragma once

#include "particles.h"

#include <tbb/cache_aligned_allocator.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

namespace sphfx {

/// A thread's own working array (the solvers' and the surfacer's per-thread
/// candidate buffers, DFSPH's neighbour lists): allocated on whole cache
/// lines, so that no line of one is also another's. The gathers write them
/// for every cell; a line
/// that two threads' buffers shared moved between the cores all along
/// (docs/speed.md: of two identical two-thread solvers in one process one
/// ran 11 % slower, 18 % with every thread's buffers from one malloc arena).
template <class T>
using ThreadArray = std::vector<T, tbb::cache_aligned_allocator<T>>;

class NeighborGrid {
public:
    using Key = uint64_t;
    static constexpr int kMaxCellsPerAxis = 1 << 21;

    /// @param cellSize  kernel radius h [m]; the grid uses h*(1+1e-5) so that
    ///                  float rounding of a pair at exactly r = h cannot put
    ///                  it two cells apart (W(h) = 0 anyway).
    /// Throws std::invalid_argument for a bad size or more than
    /// kMaxCellsPerAxis cells along an axis.
    NeighborGrid(const Box3& domain, float cellSize);

    /// Compute cell keys and a stable counting-sort permutation.
    /// After the call, `perm()[i]` is the old index of the point that
    /// belongs at sorted position i; occupied cell c (in key order) holds
    /// sorted positions [cellStart()[c], cellStart()[c + 1]) and has key
    /// cellKeys()[c]. The caller applies the permutation.
    ///
    /// With `ids` (distinct per point), the points of a cell are ordered by
    /// id instead of by their input order: the sorted order is then a
    /// function of the set of points alone (cell key, then id), not of the
    /// order they came in, so any subset of them (a rank's slab and its
    /// halo) sorts into the same relative order as the whole.
    ///
    /// `rankScratch` (n floats the caller does not need, or null): the
    /// count pass keeps each point's cell rank there (as bits) for the
    /// scatter, which otherwise computes key and rank again.
    void build(const float* x, const float* y, const float* z, std::size_t n, const uint32_t* ids = nullptr,
               float* rankScratch = nullptr);

    /// Cell coordinate along one axis of a point's cell (keyOf's clamping).
    int cellCoord(int axis, float v) const {
        return clampedCell(v, origin_[axis], invCell_, float(dims_[axis] - 1));
    }
    /// floor((v - origin) * invCell) clamped to [0, hi] (hi a whole number),
    /// NaN to 0, without the floor: below 1 the floor is 0 or less, which
    /// clamps to 0 as truncation does, and above it truncation is the floor
    /// and commutes with the clamp to a whole hi. A loop of these vectorises
    /// (GCC's floor does not without -fno-trapping-math).
    static int clampedCell(float v, float origin, float invCell, float hi) {
        float f = (v - origin) * invCell;
        f = f > 0.f ? f : 0.f;
        f = f > hi ? hi : f;
        return int(f);
    }
    /// Where cell layer `layer` starts along an axis [m].
    float layerStart(int axis, int layer) const { return origin_[axis] + float(layer) * cell_; }
    /// Cell coordinate along one axis of an occupied cell's key.
    int keyCoord(int axis, Key key) const {
        if (axis == 0) return int(key % Key(dims_[0]));
        if (axis == 1) return int((key / Key(dims_[0])) % Key(dims_[1]));
        return int(key / (Key(dims_[0]) * Key(dims_[1])));
    }

    const std::vector<uint32_t>& perm() const { return perm_; }
    /// Start of each occupied cell in the sorted order, then n.
    const std::vector<uint32_t>& cellStart() const { return cellStart_; }
    /// Key of each occupied cell, ascending.
    const std::vector<Key>& cellKeys() const { return cells_; }
    std::size_t occupiedCells() const { return cells_.size(); }
    /// Keys the last build put aside while filling its key table by regions
    /// (a probe that would leave its region or the table's end; 0 for a
    /// table filled by one thread). Tests check that the path runs.
    std::size_t tableOverflows() const {
        std::size_t n = 0;
        for (const auto& a : overflow_) n += a.size();
        return n;
    }

    int dim(int axis) const { return dims_[axis]; }
    float cellSize() const { return cell_; }

    Key keyOf(float x, float y, float z) const {
        // NaN compares false both ways and ends up in cell 0 (cellCoord): the
        // solver reports non-finite state itself, the grid must just not crash.
        const Key c[3] = {Key(cellCoord(0, x)), Key(cellCoord(1, y)), Key(cellCoord(2, z))};
        return (c[2] * Key(dims_[1]) + c[1]) * Key(dims_[0]) + c[0];
    }
    /// keyOf for n points at once, into out: the same arithmetic in a loop
    /// the compiler vectorises (clampedCell per axis, the 64-bit key per lane).
    void keysOf(const float* x, const float* y, const float* z, std::size_t n, Key* out) const;
    /// World-space box of a cell.
    void cellBounds(Key key, float lo[3], float hi[3]) const {
        const Key c[3] = {key % Key(dims_[0]), (key / Key(dims_[0])) % Key(dims_[1]),
                          key / (Key(dims_[0]) * Key(dims_[1]))};
        for (int a = 0; a < 3; ++a) {
            lo[a] = origin_[a] + float(c[a]) * cell_;
            hi[a] = lo[a] + cell_;
        }
    }

    /// What forEachNeighborRange found for the last cell it was asked about,
    /// so that the next cell of the same row is answered from it without
    /// hash look-ups. One per thread and sweep; default-constructed = empty.
    struct Cursor {
        Key key = ~Key(0);
        uint32_t a[9], b[9];  // per row: ranks [a, b) of its occupied cells x-1..x+1 (a: their lower bound)
        bool known[9];        // whether a is that lower bound (false: none of them is occupied)
    };

    /// Calls f(begin, end) for each of the (up to) 9 non-empty contiguous
    /// sorted-index ranges covering the 27 cells around the cell `key`
    /// (which need not be occupied), in z, y order.
    template <class F>
    void forEachNeighborRange(Key key, F&& f) const {
        Cursor c;
        forEachNeighborRange(key, c, f);
    }
    /// The same, and when `key` follows the cursor's cell in its row (a
    /// sweep over cells in key order), each row's ranks come from the
    /// previous cell's: the cell that left the reach is dropped, the one
    /// that entered it is the next rank or absent. The same ranges as the
    /// look-ups (tested); at 10M particles the hash table (20 MB with the
    /// keys) misses the caches on nearly every look-up.
    template <class F>
    void forEachNeighborRange(Key key, Cursor& cur, F&& f) const {
        if (cells_.empty()) return;
        const Key nx = Key(dims_[0]), ny = Key(dims_[1]), nz = Key(dims_[2]);
        const Key cx = key % nx, cy = (key / nx) % ny, cz = key / (nx * ny);
        const Key x0 = cx > 0 ? cx - 1 : 0, x1 = cx + 1 < nx ? cx + 1 : nx - 1;
        const bool next = cx > 0 && key == cur.key + 1;
        const std::size_t m = cells_.size();
        int r = 0;
        for (Key z = cz > 0 ? cz - 1 : 0; z <= cz + 1 && z < nz; ++z)
            for (Key y = cy > 0 ? cy - 1 : 0; y <= cy + 1 && y < ny; ++y, ++r) {
                const Key mid = (z * ny + y) * nx + cx;
                uint32_t a, b;
                if (next && cur.known[r]) {
                    a = cur.a[r];
                    b = cur.b[r];
                    if (a < m && cells_[a] == mid - 2) ++a;  // x-2 left the reach (never matches at cx = 1)
                    if (cx + 1 < nx && b < m && cells_[b] == mid + 1) ++b;  // x+1 entered it
                } else {
                    // Occupied cells of a row are consecutive ranks: look up the
                    // middle one and take its occupied x-neighbours by rank.
                    uint32_t lo = find(mid), hi = lo;
                    if (lo != kNone) {
                        if (x0 < cx && lo > 0 && cells_[lo - 1] == mid - 1) --lo;
                        if (x1 > cx && hi + 1 < m && cells_[hi + 1] == mid + 1) ++hi;
                    } else {
                        lo = x0 < cx ? find(mid - 1) : kNone;
                        hi = x1 > cx ? find(mid + 1) : kNone;
                        if (lo == kNone) lo = hi;
                        if (hi == kNone) hi = lo;
                    }
                    cur.known[r] = lo != kNone;
                    a = lo != kNone ? lo : 0;
                    b = lo != kNone ? hi + 1 : 0;
                }
                cur.a[r] = a;
                cur.b[r] = b;
                if (a < b) f(cellStart_[a], cellStart_[b]);
            }
        cur.key = key;
    }

    /// Bytes held (for memory reports).
    std::size_t bytesHeld() const;
    /// Cells along the largest axis for a domain and cell size (for `check`).
    static double maxCellsPerAxis(const Box3& domain, float cellSize);

private:
    static constexpr uint32_t kNone = ~0u;
    uint32_t find(Key key) const {
        std::size_t s = slot(key);
        while (true) {
            const uint32_t r = table_[s];
            if (r == kNone) return kNone;
            if (cells_[r] == key) return r;
            s = (s + 1) & tableMask_;
        }
    }
    /// The rank of `key` (occupied), tried first as the one after `prev`
    /// (kNone: none before): the points come mostly in the previous
    /// substep's cell order, so a new run of keys is usually the next cell.
    uint32_t nextRankOf(Key key, uint32_t prev) const {
        const uint32_t r = prev + 1;  // kNone + 1 = 0
        return r < cells_.size() && cells_[r] == key ? r : find(key);
    }
    /// Puts rank k (key cells_[k]) into the table: linear probing from its
    /// home slot, wrapping round.
    void insert(uint32_t k) {
        std::size_t s = slot(cells_[k]);
        while (table_[s] != kNone) s = (s + 1) & tableMask_;
        table_[s] = k;
    }
    /// build()'s key table for a large table, by regions in parallel.
    void fillTableByRegions(std::size_t regions);
    std::size_t slot(Key key) const { return std::size_t((key * 0x9E3779B97F4A7C15ull) >> tableShift_); }

    float origin_[3];
    float invCell_;
    float cell_;
    int dims_[3];
    std::vector<uint32_t> perm_;
    std::vector<Key> cells_;           // occupied cells' keys, ascending
    std::vector<uint32_t> cellStart_;  // size occupiedCells() + 1
    std::vector<uint32_t> table_;      // key -> rank (the key is cells_[rank]), open addressing, linear probing
    std::size_t tableMask_ = 0;
    int tableShift_ = 64;
    std::vector<uint32_t> counts_;     // per chunk and cell (the parallel counting sort)
    std::vector<std::vector<uint32_t>> overflow_;  // per table region, ranks put aside (build)
    std::vector<uint32_t> regionCounts_, regionStart_, byRegion_;  // ranks grouped by table region (build)
    std::vector<std::vector<Key>> heads_;  // per block, keys where a run of equal keys starts
};

/// Apply a gather permutation in place: a[i] = old a[perm[i]], using `scratch`
/// (same element type, resized as needed) and swapping buffers.
template <class T>
void applyPermutation(std::vector<T>& a, const std::vector<uint32_t>& perm, std::vector<T>& scratch);
/// Every per-particle array of a frame in use (positions, velocities, id,
/// fluid, death, solver state; density and pressure only with
/// `withDensity`: a solver recomputes them after its sort), in few
/// parallel passes: as many float arrays per pass as there are scratch
/// vectors (each then swapped with its scratch), the id's bits through one
/// of them (copied back in the next pass), the fluid bytes in the first.
/// The scratch vectors (one at least, none of them an array permuted here)
/// end holding old buffers of size perm.size().
void applyPermutation(ParticleFrame& f, const std::vector<uint32_t>& perm, bool withDensity,
                      std::span<std::vector<float>* const> scratch, std::vector<uint8_t>& byteScratch);

/// The i < n with pred(i) (read-only, any thread), ascending. In parallel
/// over blocks of 4096: a count per block, a prefix over the blocks, then
/// each block writes its rows at its offset; the same list whatever the
/// thread count.
template <class Pred>
std::vector<uint32_t> rowsWhere(std::size_t n, Pred&& pred) {
    constexpr std::size_t kBlock = 4096;
    const std::size_t blocks = (n + kBlock - 1) / kBlock;
    std::vector<std::size_t> at(blocks + 1, 0);
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        std::size_t c = 0;
        for (std::size_t i = b * kBlock, e = std::min(n, i + kBlock); i < e; ++i) c += pred(i) ? 1 : 0;
        at[b + 1] = c;
    });
    for (std::size_t b = 0; b < blocks; ++b) at[b + 1] += at[b];
    std::vector<uint32_t> rows(at[blocks]);
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        std::size_t o = at[b];
        for (std::size_t i = b * kBlock, e = std::min(n, i + kBlock); i < e; ++i)
            if (pred(i)) rows[o++] = uint32_t(i);
    });
    return rows;
}

/// compactParticles' gather: p becomes the rows `kept` (ascending) of p,
/// every array in use (density and pressure too), gathered as
/// applyPermutation does.
void keepRows(ParticleFrame& p, const std::vector<uint32_t>& kept);

/// keepRows for a frame whose rows before `first` all stay: p becomes its
/// rows [0, first) followed by the rows `tail` (ascending, each >= first),
/// every array in use, moved in place (serial: the tail is a substep's
/// newborns, not the frame).
void keepTailRows(ParticleFrame& p, std::size_t first, const std::vector<uint32_t>& tail);

/// Keep the particles where keep(i), in their order (rowsWhere, then
/// keepRows: parallel, the same particles whatever the thread count).
template <class Keep>
void compactParticles(ParticleFrame& p, Keep&& keep) {
    const std::vector<uint32_t> kept = rowsWhere(p.size(), keep);
    if (kept.size() != p.size()) keepRows(p, kept);
}

} // namespace sphfx
