#include "sources.h"

#include "neighbor_grid.h"
#include "sim_params.h"

#include <cmath>
#include <unordered_map>

namespace sphfx {

int latticeCount(double extent, double spacing) {
    if (!(extent > 0) || !(spacing > 0)) return 0;
    return int(std::floor(extent / spacing + 1e-4));
}

std::size_t fillBox(const Box3& box, float spacing, uint8_t fluid, bool multiFluid, ParticleFrame& out,
                    uint32_t& nextId) {
    int n[3];
    double start[3];
    for (int a = 0; a < 3; ++a) {
        const double L = double(box.max[a]) - double(box.min[a]);
        n[a] = latticeCount(L, spacing);
        start[a] = box.min[a] + 0.5 * (L - double(n[a]) * spacing) + 0.5 * spacing;
    }
    const std::size_t count = std::size_t(n[0]) * n[1] * n[2];
    std::size_t i = out.append(count, multiFluid, fluid, !out.death.empty());
    for (int k = 0; k < n[2]; ++k)
        for (int j = 0; j < n[1]; ++j)
            for (int l = 0; l < n[0]; ++l, ++i) {
                out.px[i] = float(start[0] + l * double(spacing));
                out.py[i] = float(start[1] + j * double(spacing));
                out.pz[i] = float(start[2] + k * double(spacing));
                out.vx[i] = out.vy[i] = out.vz[i] = 0.f;
                out.density[i] = 0.f;
                out.id[i] = nextId++;
            }
    return count;
}

ParticleFrame buildInitialParticles(const SimParams& params, uint32_t& nextId, std::vector<SourceOverlap>* overlaps) {
    ParticleFrame out;
    const bool multi = params.fluids.size() > 1;
    const uint32_t firstId = nextId;
    // Sources are a union: a particle closer than half a spacing to one an
    // earlier source placed (any fluid) is left out; otherwise overlapping
    // sources would put two particles on one site (twice the mass, and no
    // direction to push them apart) or half a spacing apart (pressure
    // shocks). Kept particles are hashed by lattice cell of size s.
    const float s = params.particleSpacing, r2 = 0.25f * s * s;
    std::unordered_map<uint64_t, std::vector<uint32_t>> placed;
    auto key = [&](int64_t x, int64_t y, int64_t z) {
        return (uint64_t(x & 0x1fffff) << 42) | (uint64_t(y & 0x1fffff) << 21) | uint64_t(z & 0x1fffff);
    };
    auto cellOf = [&](float v) { return int64_t(std::floor(double(v) / s)); };
    std::vector<uint8_t> keep;
    std::size_t sourcesLeft = 0;
    for (const auto& fl : params.fluids) sourcesLeft += fl.boxSources.size() + fl.fills.size();
    auto source = [&](std::size_t f, int index, bool box, std::size_t begin) {
        --sourcesLeft;
        const std::size_t end = out.size();
        keep.resize(end, 1);
        std::size_t dropped = 0;
        if (!placed.empty())
            for (std::size_t i = begin; i < end; ++i) {
                const int64_t cx = cellOf(out.px[i]), cy = cellOf(out.py[i]), cz = cellOf(out.pz[i]);
                for (int64_t dz = -1; dz <= 1 && keep[i]; ++dz)
                    for (int64_t dy = -1; dy <= 1 && keep[i]; ++dy)
                        for (int64_t dx = -1; dx <= 1 && keep[i]; ++dx) {
                            const auto it = placed.find(key(cx + dx, cy + dy, cz + dz));
                            if (it == placed.end()) continue;
                            for (uint32_t j : it->second) {
                                const float ex = out.px[i] - out.px[j], ey = out.py[i] - out.py[j],
                                            ez = out.pz[i] - out.pz[j];
                                if (ex * ex + ey * ey + ez * ez < r2) {
                                    keep[i] = 0;
                                    break;
                                }
                            }
                        }
                dropped += !keep[i];
            }
        if (sourcesLeft > 0)  // the last source's particles are never looked up
            for (std::size_t i = begin; i < end; ++i)
                if (keep[i]) placed[key(cellOf(out.px[i]), cellOf(out.py[i]), cellOf(out.pz[i]))].push_back(uint32_t(i));
        if (dropped && overlaps) overlaps->push_back({f, index, box, dropped, end - begin});
    };
    for (std::size_t f = 0; f < params.fluids.size(); ++f) {
        int k = 0;
        for (const Box3& b : params.fluids[f].boxSources) {
            const std::size_t begin = out.size();
            fillBox(b, params.particleSpacing, uint8_t(f), multi, out, nextId);
            source(f, k++, true, begin);
        }
        k = 0;
        for (const FillSource& fs : params.fluids[f].fills) {
            const std::size_t begin = out.size();
            fillShape(fs, params.domain, params.particleSpacing, uint8_t(f), multi, out, nextId);
            source(f, k++, false, begin);
        }
    }
    std::size_t n = 0;
    for (uint8_t k : keep) n += k;
    if (n != out.size()) {
        compactParticles(out, [&](std::size_t i) { return keep[i] != 0; });
        for (std::size_t i = 0; i < out.size(); ++i) out.id[i] = firstId + uint32_t(i);  // 0..N-1 again
        nextId = firstId + uint32_t(out.size());
    }
    return out;
}

} // namespace sphfx
