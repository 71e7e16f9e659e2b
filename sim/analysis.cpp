#include "analysis.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace sphfx {

double surgeFrontX(const ParticleFrame& p, float spacing, double xStart, int minCount) {
    if (p.empty()) return xStart;
    double xmax = xStart;
    for (float x : p.px) xmax = std::max(xmax, double(x));
    const std::size_t bins = std::size_t((xmax - xStart) / spacing) + 2;
    std::vector<int> count(bins, 0);
    std::vector<double> far(bins, xStart);
    for (std::size_t i = 0; i < p.size(); ++i) {
        const double x = p.px[i];
        if (x < xStart) continue;
        const std::size_t b = std::min(bins - 1, std::size_t((x - xStart) / spacing));
        ++count[b];
        far[b] = std::max(far[b], x);
    }
    double front = xStart;
    for (std::size_t b = 0; b < bins; ++b) {
        if (count[b] < minCount) break;
        front = far[b] + 0.5 * spacing;
    }
    return front;
}

std::array<double, 3> totalMomentum(const ParticleFrame& p, double m) {
    std::array<double, 3> s{0, 0, 0};
    for (std::size_t i = 0; i < p.size(); ++i) {
        s[0] += m * p.vx[i];
        s[1] += m * p.vy[i];
        s[2] += m * p.vz[i];
    }
    return s;
}

double kineticEnergy(const ParticleFrame& p, double m) {
    double e = 0;
    for (std::size_t i = 0; i < p.size(); ++i)
        e += 0.5 * m * (double(p.vx[i]) * p.vx[i] + double(p.vy[i]) * p.vy[i] + double(p.vz[i]) * p.vz[i]);
    return e;
}

double momentumMagnitudeSum(const ParticleFrame& p, double m) {
    double e = 0;
    for (std::size_t i = 0; i < p.size(); ++i)
        e += m * std::sqrt(double(p.vx[i]) * p.vx[i] + double(p.vy[i]) * p.vy[i] + double(p.vz[i]) * p.vz[i]);
    return e;
}

} // namespace sphfx
