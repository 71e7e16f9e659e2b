#include "sources.h"

#include "sim_params.h"

#include <cmath>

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

ParticleFrame buildInitialParticles(const SimParams& params, uint32_t& nextId) {
    ParticleFrame out;
    const bool multi = params.fluids.size() > 1;
    for (std::size_t f = 0; f < params.fluids.size(); ++f) {
        for (const Box3& b : params.fluids[f].boxSources)
            fillBox(b, params.particleSpacing, uint8_t(f), multi, out, nextId);
        for (const FillSource& s : params.fluids[f].fills)
            fillShape(s, params.domain, params.particleSpacing, uint8_t(f), multi, out, nextId);
    }
    return out;
}

} // namespace sphfx
