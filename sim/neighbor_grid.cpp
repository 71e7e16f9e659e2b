#include "neighbor_grid.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>
#include <tbb/task_arena.h>

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>
#include <string>

namespace sphfx {

namespace {
constexpr float kCellInflation = 1.0f + 1e-5f;
constexpr std::size_t kGrain = 4096;
constexpr std::size_t kSerialMergeBlocks = 64;  // build(): up to 262,144 points the cell list is merged by one thread
}

double NeighborGrid::maxCellsPerAxis(const Box3& d, float cellSize) {
    double c = 1;
    for (int a = 0; a < 3; ++a)
        c = std::max(c, std::ceil(double(d.max[a] - d.min[a]) / (double(cellSize) * kCellInflation)));
    return c;
}

NeighborGrid::NeighborGrid(const Box3& domain, float cellSize) {
    if (!(cellSize > 0.f) || !std::isfinite(cellSize))
        throw std::invalid_argument("NeighborGrid: cell size must be positive and finite");
    cell_ = cellSize * kCellInflation;
    invCell_ = 1.0f / cell_;
    for (int a = 0; a < 3; ++a) {
        const double cells = std::ceil(double(domain.max[a] - domain.min[a]) / cell_);
        if (!(cells <= kMaxCellsPerAxis))
            throw std::invalid_argument(fmt::format("NeighborGrid: the domain spans {:.4g} cells of the kernel radius "
                                                    "along {}; at most {}",
                                                    cells, "xyz"[a], kMaxCellsPerAxis));
        origin_[a] = domain.min[a];
        dims_[a] = int(std::max(1.0, cells));
    }
}

void NeighborGrid::keysOf(const float* __restrict x, const float* __restrict y, const float* __restrict z,
                          std::size_t n, Key* __restrict out) const {
    const float o0 = origin_[0], o1 = origin_[1], o2 = origin_[2], s = invCell_;
    const float h0 = float(dims_[0] - 1), h1 = float(dims_[1] - 1), h2 = float(dims_[2] - 1);
    const Key nx = Key(dims_[0]), ny = Key(dims_[1]);
#pragma omp simd
    for (std::size_t i = 0; i < n; ++i)
        out[i] = (Key(clampedCell(z[i], o2, s, h2)) * ny + Key(clampedCell(y[i], o1, s, h1))) * nx +
                 Key(clampedCell(x[i], o0, s, h0));
}

void NeighborGrid::build(const float* x, const float* y, const float* z, std::size_t n, const uint32_t* ids,
                         float* rankScratch) {
    resizeWithHeadroom(perm_, n);
    const std::size_t blocks = (n + kGrain - 1) / kGrain;
    heads_.resize(blocks);
    // Per block the keys that start a run of equal keys (the input is mostly
    // in the previous substep's cell order, so runs are long).
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        // The heads are kept in the block's key array and copied out once: a
        // push_back per head wrote the vector's end pointer, which shares a
        // cache line with the neighbouring blocks' (images come in short
        // runs: with two threads this pass took 2.6x one thread's time).
        const std::size_t i0 = b * kGrain, len = std::min(n, i0 + kGrain) - i0;
        Key keys[kGrain];
        keysOf(x + i0, y + i0, z + i0, len, keys);
        std::size_t w = 0;
        for (std::size_t j = 0; j < len; ++j)
            if (w == 0 || keys[w - 1] != keys[j]) keys[w++] = keys[j];
        std::sort(keys, keys + w);
        w = std::size_t(std::unique(keys, keys + w) - keys);
        auto& h = heads_[b];
        h.assign(keys, keys + w);
        if (h.capacity() > h.size() + h.size() / 4 + 64) h.shrink_to_fit();  // e.g. an unsorted first build left it large
    });
    // The occupied cells, ascending, and a key -> rank table at most half
    // full. Up to kSerialMergeBlocks blocks (a bounded size) the blocks'
    // sorted heads are merged by one thread: four parallel passes over a few
    // thousand keys cost more in starting and joining than the merge does.
    // Beyond it nothing here is serial over the cells or points: the heads
    // are concatenated at offsets from a prefix over the blocks, sorted in
    // parallel, and the duplicates across blocks dropped by a parallel
    // compaction (each block's survivors into its heads_ vector, no longer
    // needed, then back).
    std::vector<std::size_t> at(blocks + 1, 0);
    for (std::size_t b = 0; b < blocks; ++b) at[b + 1] = at[b] + heads_[b].size();
    resizeWithHeadroom(cells_, at[blocks]);
    if (blocks <= kSerialMergeBlocks) {
        // Each block's heads are merged into the sorted keys before them from
        // where its first key belongs: the points come in the last substep's
        // cell order, so blocks overlap only where a cell straddles their
        // border or a point changed cells, and the merge is about linear.
        for (std::size_t b = 0; b < blocks; ++b) {
            const auto mid = cells_.begin() + std::ptrdiff_t(at[b]), end = cells_.begin() + std::ptrdiff_t(at[b + 1]);
            std::copy(heads_[b].begin(), heads_[b].end(), mid);
            if (b > 0 && mid != end) std::inplace_merge(std::upper_bound(cells_.begin(), mid, *mid), mid, end);
        }
        cells_.erase(std::unique(cells_.begin(), cells_.end()), cells_.end());
    } else {
        tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
            std::copy(heads_[b].begin(), heads_[b].end(), cells_.begin() + std::ptrdiff_t(at[b]));
        });
        tbb::parallel_sort(cells_.begin(), cells_.end());
        const std::size_t all = cells_.size();
        tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
            const std::size_t i0 = all * b / blocks, e = all * (b + 1) / blocks;
            std::size_t k = 0;
            for (std::size_t i = i0; i < e; ++i) k += i == 0 || cells_[i] != cells_[i - 1];
            auto& h = heads_[b];
            h.clear();
            h.resize(k);  // exactly: capacity doubled here would be ~2 bytes per point at 1M
            Key* out = h.data();  // (not push_back: see the first pass)
            for (std::size_t i = i0; i < e; ++i)
                if (i == 0 || cells_[i] != cells_[i - 1]) *out++ = cells_[i];
        });
        for (std::size_t b = 0; b < blocks; ++b) at[b + 1] = at[b] + heads_[b].size();
        tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
            std::copy(heads_[b].begin(), heads_[b].end(), cells_.begin() + std::ptrdiff_t(at[b]));
        });
        cells_.resize(at[blocks]);
    }
    if (cells_.capacity() > cells_.size() + cells_.size() / 4 + 64) cells_.shrink_to_fit();
    const std::size_t m = cells_.size();
    int bits = 4;
    while ((std::size_t(1) << bits) < 2 * m) ++bits;
    tableMask_ = (std::size_t(1) << bits) - 1;
    tableShift_ = 64 - bits;
    table_.resize(tableMask_ + 1);
    // A table of up to 2^19 slots (2 MiB; up to 2^18 cells, ~2M points) is
    // filled by one thread in rank order: it stays in the core's cache and
    // takes ~0.25 ms at 1M points. A larger one is filled in parallel over
    // regions of the table, one task per region: the ranks are first
    // grouped by the region of their home slot (a counting sort over blocks
    // of keys, so within a region in rank order), then each task inserts
    // its region's, probing no further than the region's end; a key whose
    // probe would leave it is put aside and inserted afterwards with
    // wrap-around (a few per region). Linear probing's invariant holds for
    // every key (the slots from its home to its place were occupied when it
    // was placed, and stay so), so find() returns its rank whatever slot it
    // took, and the permutation is the one thread's. Each task writes only
    // its own part of the table: no compare-exchange and no cache line
    // written by two cores (the eighteenth session's concurrent inserts
    // were slower than one thread at every size: the cores fought over the
    // table's lines). A probe timing build() on jittered lattices, best of
    // 10-100 builds, alternated in one binary (an environment switch):
    // 10M points (1.26M cells) 52.4-55.2 ms against 56.1-57.7 with one
    // thread (four pairs); at 1M (125k cells) regions cost 0.3 ms more than
    // one thread (5.2 against 4.9 ms), hence the size at which they start.
    const std::size_t S = table_.size();
    constexpr std::size_t kParallelTable = std::size_t(1) << 20;
    const std::size_t regions =
        S < kParallelTable ? 1 : std::min<std::size_t>(std::size_t(tbb::this_task_arena::max_concurrency()), S / 4096);
    if (regions <= 1) {  // cleared by the thread that fills it: the table stays in its cache
        std::fill(table_.begin(), table_.end(), kNone);
        overflow_.clear();
        for (std::size_t k = 0; k < m; ++k) insert(uint32_t(k));
    } else {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, table_.size(), kGrain), [&](const auto& r) {
            std::fill(table_.begin() + std::ptrdiff_t(r.begin()), table_.begin() + std::ptrdiff_t(r.end()), kNone);
        });
        fillTableByRegions(regions);
    }
    // Stable counting sort by rank over contiguous chunks, one per thread:
    // per chunk counts, per cell its start and each chunk's offset in it,
    // then every chunk scatters its points in order. Stable whatever the
    // chunking, so the result does not depend on the thread count.
    const std::size_t chunks =
        std::max<std::size_t>(1, std::min<std::size_t>(blocks, std::size_t(tbb::this_task_arena::max_concurrency())));
    const std::size_t per = (n + chunks - 1) / chunks;
    counts_.resize(chunks * m);
    tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t c) {
        uint32_t* cnt = counts_.data() + c * m;
        std::fill(cnt, cnt + m, 0u);
        Key prev = ~Key(0);
        uint32_t rank = kNone;
        Key keys[1024];
        for (std::size_t i0 = c * per, e = std::min(n, i0 + per); i0 < e; i0 += 1024) {
            const std::size_t len = std::min<std::size_t>(1024, e - i0);
            keysOf(x + i0, y + i0, z + i0, len, keys);
            for (std::size_t j = 0; j < len; ++j) {
                if (keys[j] != prev) prev = keys[j], rank = nextRankOf(keys[j], rank);
                ++cnt[rank];
                if (rankScratch) rankScratch[i0 + j] = std::bit_cast<float>(rank);
            }
        }
    });
    // Per cell its start and each chunk's offset in it: a prefix over the
    // cells in chunk order, in two passes over blocks of cells (the blocks'
    // totals, then each block from its start).
    resizeWithHeadroom(cellStart_, m + 1);
    const std::size_t cellBlocks = (m + kGrain - 1) / kGrain;
    std::vector<uint32_t> blockStart(cellBlocks + 1, 0);
    tbb::parallel_for(std::size_t(0), cellBlocks, [&](std::size_t q) {
        uint32_t sum = 0;
        for (std::size_t r = q * kGrain, e = std::min(m, r + kGrain); r < e; ++r)
            for (std::size_t c = 0; c < chunks; ++c) sum += counts_[c * m + r];
        blockStart[q + 1] = sum;
    });
    for (std::size_t q = 0; q < cellBlocks; ++q) blockStart[q + 1] += blockStart[q];
    tbb::parallel_for(std::size_t(0), cellBlocks, [&](std::size_t q) {
        uint32_t run = blockStart[q];
        for (std::size_t r = q * kGrain, e = std::min(m, r + kGrain); r < e; ++r) {
            cellStart_[r] = run;
            for (std::size_t c = 0; c < chunks; ++c) {
                const uint32_t k = counts_[c * m + r];
                counts_[c * m + r] = run;
                run += k;
            }
        }
    });
    cellStart_[m] = blockStart[cellBlocks];
    tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t c) {
        uint32_t* off = counts_.data() + c * m;
        Key prev = ~Key(0);
        uint32_t rank = kNone;
        const std::size_t i0 = c * per, e = std::min(n, i0 + per);
        if (rankScratch) {  // the ranks the count pass wrote
            for (std::size_t i = i0; i < e; ++i) perm_[off[std::bit_cast<uint32_t>(rankScratch[i])]++] = uint32_t(i);
            return;
        }
        for (std::size_t i = i0; i < e; ++i) {
            const Key k = keyOf(x[i], y[i], z[i]);  // again (no scratch to keep the ranks in)
            if (k != prev) prev = k, rank = nextRankOf(k, rank);
            perm_[off[rank]++] = uint32_t(i);
        }
    });
    if (!ids) return;
    // Within each cell by id: an insertion sort (a cell holds ~8 points and
    // keeps its order from substep to substep, so it is nearly sorted).
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, m, 1024), [&](const auto& r) {
        for (std::size_t c = r.begin(); c != r.end(); ++c) {
            uint32_t* q = perm_.data() + cellStart_[c];
            const std::size_t len = cellStart_[c + 1] - cellStart_[c];
            for (std::size_t i = 1; i < len; ++i) {
                const uint32_t v = q[i], key = ids[v];
                std::size_t j = i;
                for (; j > 0 && ids[q[j - 1]] > key; --j) q[j] = q[j - 1];
                q[j] = v;
            }
        }
    });
}

void NeighborGrid::fillTableByRegions(std::size_t regions) {
    const std::size_t m = cells_.size(), S = table_.size();
    const int bits = 64 - tableShift_;  // S = 2^bits
    // Slot s lies in region (s regions) >> bits, i.e. [lo(g), lo(g + 1)).
    auto regionOf = [&](std::size_t s) { return (s * regions) >> bits; };
    auto lo = [&](std::size_t g) { return (g * S + regions - 1) / regions; };
    const std::size_t keyBlocks = (m + kGrain - 1) / kGrain;
    regionCounts_.assign(keyBlocks * regions, 0);
    tbb::parallel_for(std::size_t(0), keyBlocks, [&](std::size_t q) {
        uint32_t* c = regionCounts_.data() + q * regions;
        for (std::size_t k = q * kGrain, e = std::min(m, k + kGrain); k < e; ++k) ++c[regionOf(slot(cells_[k]))];
    });
    // (region, block) order: a region's ranks contiguous, its blocks ascending
    regionStart_.assign(regions + 1, 0);
    uint32_t run = 0;
    for (std::size_t g = 0; g < regions; ++g) {
        regionStart_[g] = run;
        for (std::size_t q = 0; q < keyBlocks; ++q) {
            const uint32_t c = regionCounts_[q * regions + g];
            regionCounts_[q * regions + g] = run;
            run += c;
        }
    }
    regionStart_[regions] = run;
    byRegion_.resize(m);
    tbb::parallel_for(std::size_t(0), keyBlocks, [&](std::size_t q) {
        uint32_t* at = regionCounts_.data() + q * regions;
        for (std::size_t k = q * kGrain, e = std::min(m, k + kGrain); k < e; ++k)
            byRegion_[at[regionOf(slot(cells_[k]))]++] = uint32_t(k);
    });
    overflow_.resize(regions);
    tbb::parallel_for(std::size_t(0), regions, [&](std::size_t g) {
        const std::size_t hi = lo(g + 1);
        auto& aside = overflow_[g];
        aside.clear();
        for (uint32_t i = regionStart_[g]; i < regionStart_[g + 1]; ++i) {
            const uint32_t k = byRegion_[i];
            std::size_t s = slot(cells_[k]);
            while (s < hi && table_[s] != kNone) ++s;
            if (s == hi) aside.push_back(k);
            else table_[s] = k;
        }
    });
    for (const auto& aside : overflow_)
        for (const uint32_t k : aside) insert(k);
}

std::size_t NeighborGrid::bytesHeld() const {
    std::size_t scratch = 0;  // the build's: run heads, the table's regions
    for (const auto& h : heads_) scratch += h.capacity() * sizeof(Key);
    for (const auto& a : overflow_) scratch += a.capacity() * sizeof(uint32_t);
    scratch += (regionCounts_.capacity() + regionStart_.capacity() + byRegion_.capacity()) * sizeof(uint32_t);
    return cells_.capacity() * sizeof(Key) +
           (perm_.capacity() + cellStart_.capacity() + table_.capacity() + counts_.capacity()) *
               sizeof(uint32_t) +
           scratch;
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

void applyPermutation(ParticleFrame& f, const std::vector<uint32_t>& perm, bool withDensity,
                      std::span<std::vector<float>* const> scratch, std::vector<uint8_t>& byteScratch) {
    // One parallel pass costs ~3 us of waking and joining the threads: at 10k
    // particles a pass per array (nine with the id's copy back) was about as
    // much as the copying. Pass 0: the id's bits into scratch 0, floats into
    // the others, the fluid bytes; pass 1: the id back from scratch 0, floats
    // into the others; then floats into every scratch. The same bytes as one
    // pass per array.
    if (scratch.empty()) throw std::invalid_argument("applyPermutation: no scratch vector");
    const std::size_t n = perm.size(), S = scratch.size();
    std::vector<std::vector<float>*> floats = {&f.px, &f.py, &f.pz, &f.vx, &f.vy, &f.vz};
    if (withDensity) {
        floats.push_back(&f.density);
        if (!f.pressure.empty()) floats.push_back(&f.pressure);
    }
    if (!f.death.empty()) floats.push_back(&f.death);
    for (auto& a : f.state) floats.push_back(&a);
    for (auto* s : scratch)
        if (std::find(floats.begin(), floats.end(), s) != floats.end())
            throw std::invalid_argument("applyPermutation: a scratch vector is an array it permutes");
    for (auto* s : scratch) s->resize(n);
    const bool bytes = !f.fluid.empty();
    if (bytes) byteScratch.resize(n);
    std::size_t next = 0;  // the first float array not yet permuted
    for (int pass = 0; pass == 0 || pass == 1 || next < floats.size(); ++pass) {
        const std::size_t first = pass < 2 ? 1 : 0;  // scratch 0 holds the id's bits in passes 0 and 1
        const std::size_t take = std::min(S - first, floats.size() - next);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kGrain), [&](const auto& r) {
            for (std::size_t k = 0; k < take; ++k) {
                const float* in = floats[next + k]->data();
                float* out = scratch[first + k]->data();
                for (std::size_t i = r.begin(); i != r.end(); ++i) out[i] = in[perm[i]];
            }
            float* idBits = scratch[0]->data();
            if (pass == 0) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) idBits[i] = std::bit_cast<float>(f.id[perm[i]]);
                if (bytes)
                    for (std::size_t i = r.begin(); i != r.end(); ++i) byteScratch[i] = f.fluid[perm[i]];
            } else if (pass == 1) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) f.id[i] = std::bit_cast<uint32_t>(idBits[i]);
            }
        });
        for (std::size_t k = 0; k < take; ++k) {
            floats[next + k]->swap(*scratch[first + k]);
            scratch[first + k]->resize(n);  // an old buffer (keepRows: longer than n)
        }
        next += take;
        if (pass == 0) {
            f.id.resize(n);  // (a subset: keepRows) every old row has been read
            if (bytes) f.fluid.swap(byteScratch);
        }
    }
}

void keepRows(ParticleFrame& p, const std::vector<uint32_t>& kept) {
    std::vector<float> a, b, c;
    std::vector<float>* scratch[3] = {&a, &b, &c};
    std::vector<uint8_t> bytes;
    applyPermutation(p, kept, true, scratch, bytes);
}

void keepTailRows(ParticleFrame& p, std::size_t first, const std::vector<uint32_t>& tail) {
    const std::size_t n = p.size();
    for (std::size_t k = 0; k < tail.size(); ++k)
        if (tail[k] < first + k || tail[k] >= n || (k && tail[k] <= tail[k - 1]))
            throw std::invalid_argument("keepTailRows: rows not ascending from first");
    auto squeeze = [&](auto& a) {  // (row first + k <= tail[k]: a forward copy reads before it writes)
        if (a.empty()) return;
        if (a.size() != n) throw std::invalid_argument("keepTailRows: an array not of the frame's length");
        for (std::size_t k = 0; k < tail.size(); ++k) a[first + k] = a[tail[k]];
    };
    squeeze(p.px), squeeze(p.py), squeeze(p.pz), squeeze(p.vx), squeeze(p.vy), squeeze(p.vz);
    squeeze(p.density), squeeze(p.pressure), squeeze(p.id), squeeze(p.fluid), squeeze(p.death);
    for (auto& a : p.state) squeeze(a);
    p.resize(first + tail.size());
}

template void applyPermutation<float>(std::vector<float>&, const std::vector<uint32_t>&, std::vector<float>&);
template void applyPermutation<uint32_t>(std::vector<uint32_t>&, const std::vector<uint32_t>&, std::vector<uint32_t>&);
template void applyPermutation<uint8_t>(std::vector<uint8_t>&, const std::vector<uint32_t>&, std::vector<uint8_t>&);
template void applyPermutation<uint16_t>(std::vector<uint16_t>&, const std::vector<uint32_t>&, std::vector<uint16_t>&);

} // namespace sphfx
