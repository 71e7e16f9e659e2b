// Issue 11's boundary choice, measured: how well each solid-boundary model
// represents a collider's solid inside a fluid particle's kernel, what it
// costs to build and to hold, and what one query costs.
//
//   samples     the solver's own collider samples (sampleColliderBoundaries:
//               the fluid lattice's points within h + s/2 inside the solid and
//               up to s/2 outside, each weighted by its cell's solid share);
//               the term is sum_b V_b W(x - x_b), V_b = share x the lattice
//               volume (DFSPH's cubic spline, its lattice-calibrated volume).
//   density map the solid's kernel integral I(x) = int_solid W(x - y) dy
//               (Koschier & Bender 2017) on a grid of spacing D, trilinear.
//   volume map  Bender et al. 2019 as design/dfsph-boundaries.md describes
//               SPlisHSPlasH's: V_B(x) = 0.8 int_{|xi|<h} gamma(phi(x + xi)),
//               gamma = 1 inside and W(phi)/W(0) for 0 < phi < h, on a grid
//               of spacing D, trilinear; the term is V_B W(x - x_b) with
//               x_b = x - max(phi + r/2, 2r) n (r = s/2), phi and n exact.
//
// Truth: the closed form of I for a plane, I(d) = int_d^h W(r) 2 pi r (r - d)
// dr, and for a sphere (solid or cavity) the shell integral of W times the
// shell's solid share. Errors are in units of rho0 (the term is a density
// fraction) and, for the gradient, of |grad I| at the surface.
//
// Usage: boundary_models [--spacing S] [--reps N]
//   prints the accuracy table (planes at four offsets and two tilts, a
//   sphere and a spherical cavity of radius 3h), where the volume map's
//   term balances a flat wall, and, on the torus of configs/torus_box.yaml
//   (R 0.25 m, r 0.08 m, spacing 0.0135 m), memory, build and query cost
//   (README, "Boundary models compared"). ~45 s on 2 cores.
//
// The maps' node values come from a midpoint rule over the kernel ball
// (spacing h/12, the solid share of each point's cell as the samples
// take theirs; its own error at the test points is printed); the maps are
// trilinear here, where SPlisHSPlasH interpolates cubically, so their
// interpolation figures are upper bounds for that.
#include "kernels.h"
#include "scene.h"
#include "sph_core.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

using namespace sphfx;

namespace {
using Clock = std::chrono::steady_clock;
double seconds(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
constexpr double kPi = std::numbers::pi;

struct V3 {
    double x = 0, y = 0, z = 0;
};
V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V3 operator*(double s, V3 a) { return {s * a.x, s * a.y, s * a.z}; }
double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
double norm(V3 a) { return std::sqrt(dot(a, a)); }

/// The cubic spline in double (the solver's CubicKernel, for the truth).
struct Cubic {
    double h, sigma;
    explicit Cubic(double hh) : h(hh), sigma(8.0 / (kPi * hh * hh * hh)) {}
    double W(double r) const {
        const double q = r / h;
        if (q >= 1) return 0;
        if (q <= 0.5) return sigma * (6 * q * q * q - 6 * q * q + 1);
        return sigma * 2 * (1 - q) * (1 - q) * (1 - q);
    }
    double dW(double r) const {  // dW/dr
        const double q = r / h;
        if (q >= 1) return 0;
        if (q <= 0.5) return sigma * (18 * q * q - 12 * q) / h;
        return -sigma * 6 * (1 - q) * (1 - q) / h;
    }
};

/// int_a^b f by composite Simpson with n (even) intervals.
double simpson(const std::function<double(double)>& f, double a, double b, int n = 2000) {
    if (b <= a) return 0;
    const double dx = (b - a) / n;
    double s = f(a) + f(b);
    for (int k = 1; k < n; ++k) s += (k % 2 ? 4 : 2) * f(a + k * dx);
    return s * dx / 3;
}

/// An analytic solid: signed distance (negative inside) and outward normal.
struct Shape {
    std::function<double(V3)> phi;
    std::function<V3(V3)> normal;
    /// Closed-form solid integral I(x) and its gradient.
    std::function<double(V3)> exactI;
    std::function<V3(V3)> exactGradI;
};

Shape plane(V3 n, double c, const Cubic& k) {
    // solid where n.x < c (n unit, pointing into the fluid)
    Shape s;
    s.phi = [=](V3 x) { return dot(n, x) - c; };
    s.normal = [=](V3) { return n; };
    auto I = [k](double d) {  // d >= 0: the fluid side
        if (d >= k.h) return 0.0;
        if (d < 0) return 1.0 - simpson([&](double r) { return k.W(r) * 2 * kPi * r * (r + d); }, -d, k.h);
        return simpson([&](double r) { return k.W(r) * 2 * kPi * r * (r - d); }, d, k.h);
    };
    auto dI = [k](double d) {  // dI/dd
        if (d >= k.h || d < 0) return 0.0;
        return -simpson([&](double r) { return k.W(r) * 2 * kPi * r; }, d, k.h);
    };
    s.exactI = [=](V3 x) { return I(dot(n, x) - c); };
    s.exactGradI = [=](V3 x) { return dI(dot(n, x) - c) * n; };
    return s;
}

/// A sphere of radius R about c: solid inside (cavity = false) or solid
/// outside it (a spherical cavity holding the fluid).
Shape sphere(V3 c, double R, bool cavity, const Cubic& k) {
    Shape s;
    const double sign = cavity ? -1 : 1;
    s.phi = [=](V3 x) { return sign * (norm(x - c) - R); };
    s.normal = [=](V3 x) {
        const V3 d = x - c;
        return (sign / norm(d)) * d;
    };
    auto I = [=](double rc) {  // rc: distance from the centre
        return simpson(
            [&](double r) {
                if (r <= 0) return 0.0;
                // the share of the shell |y - x| = r inside the sphere
                double t = (R * R - rc * rc - r * r) / (2 * rc * r);
                t = std::clamp(t, -1.0, 1.0);
                double in = 0.5 * (t + 1);
                if (cavity) in = 1 - in;
                return k.W(r) * 4 * kPi * r * r * in;
            },
            0, k.h);
    };
    s.exactI = [=](V3 x) { return I(norm(x - c)); };
    s.exactGradI = [=](V3 x) {  // radial: central difference of the closed form
        const V3 d = x - c;
        const double rc = norm(d), e = 1e-4 * k.h;
        return ((I(rc + e) - I(rc - e)) / (2 * e) / rc) * d;
    };
    return s;
}

/// A ShapeField over an analytic shape (the samples' builder queries it).
class AnalyticField final : public ShapeField {
public:
    AnalyticField(Shape s, Box3 b) : s_(std::move(s)), b_(b) {}
    struct Q final : ShapeQuery {
        const Shape* s;
        float distance(const float p[3]) override { return float(s->phi({p[0], p[1], p[2]})); }
        void normal(const float p[3], float n[3]) override {
            const V3 v = s->normal({p[0], p[1], p[2]});
            n[0] = float(v.x), n[1] = float(v.y), n[2] = float(v.z);
        }
    };
    std::unique_ptr<ShapeQuery> query() const override {
        auto q = std::make_unique<Q>();
        q->s = &s_;
        return q;
    }
    Box3 bounds() const override { return b_; }
    float band() const override { return 1e30f; }

private:
    Shape s_;
    Box3 b_;
};

/// Quadrature over the kernel ball: midpoint points of a regular grid of
/// spacing h / m, weights smoothed at the ball's edge over one spacing.
struct BallRule {
    std::vector<V3> xi;
    std::vector<double> w;
    double delta;
    BallRule(double h, int m) : delta(h / m) {
        for (int a = -m; a < m; ++a)
            for (int b = -m; b < m; ++b)
                for (int c = -m; c < m; ++c) {
                    const V3 p{(a + 0.5) * delta, (b + 0.5) * delta, (c + 0.5) * delta};
                    const double in = std::clamp(0.5 - (norm(p) - h) / delta, 0.0, 1.0);
                    if (in > 0) xi.push_back(p), w.push_back(in * delta * delta * delta);
                }
    }
};

/// Density-map node values: I = int W(|xi|) chi(x + xi), chi the solid
/// share of the point's cell (1/2 - phi / delta, clamped: exact for a
/// plane through a cell to first order, as the samples' share is), and
/// into g its gradient, -int chi(x + xi) dW/dr xi / |xi| (the map stores
/// it: the gradient of a trilinear I is a step function, 18-25 % off at
/// D = s/2).
double densityIntegral(const Shape& s, const Cubic& k, const BallRule& q, V3 x, V3& g) {
    double sum = 0;
    g = {};
    for (std::size_t u = 0; u < q.xi.size(); ++u) {
        const double chi = std::clamp(0.5 - s.phi(x + q.xi[u]) / q.delta, 0.0, 1.0);
        if (chi <= 0) continue;
        const double r = norm(q.xi[u]);
        sum += q.w[u] * chi * k.W(r);
        if (r > 0) g = g + (-q.w[u] * chi * k.dW(r) / r) * q.xi[u];
    }
    return sum;
}
/// Volume-map node value (the recipe above).
double volumeIntegral(const Shape& s, const Cubic& k, const BallRule& q, V3 x) {
    double sum = 0;
    const double w0 = k.W(0);
    for (std::size_t u = 0; u < q.xi.size(); ++u) {
        const double phi = s.phi(x + q.xi[u]);
        const double g = phi <= 0 ? 1.0 : (phi < k.h ? k.W(phi) / w0 : 0.0);
        sum += q.w[u] * g;
    }
    return 0.8 * sum;
}

/// Fields on a regular grid (origin o, spacing D), C channels, trilinear.
struct Grid {
    V3 o;
    double D = 1;
    int n[3] = {0, 0, 0};
    int C = 1;
    std::vector<float> v;
    float* at(int i, int j, int l) { return &v[((std::size_t(l) * n[1] + j) * n[0] + i) * C]; }
    const float* at(int i, int j, int l) const { return &v[((std::size_t(l) * n[1] + j) * n[0] + i) * C]; }
    /// channel c at x (inside the grid), trilinear
    double sample(V3 x, int c) const {
        const double fx = (x.x - o.x) / D, fy = (x.y - o.y) / D, fz = (x.z - o.z) / D;
        const int i = std::clamp(int(std::floor(fx)), 0, n[0] - 2), j = std::clamp(int(std::floor(fy)), 0, n[1] - 2),
                  l = std::clamp(int(std::floor(fz)), 0, n[2] - 2);
        const double u = fx - i, w = fy - j, t = fz - l;
        double sum = 0;
        for (int a = 0; a < 2; ++a)
            for (int b = 0; b < 2; ++b)
                for (int e = 0; e < 2; ++e)
                    sum += (a ? u : 1 - u) * (b ? w : 1 - w) * (e ? t : 1 - t) * at(i + a, j + b, l + e)[c];
        return sum;
    }
    double bytes() const { return double(v.size()) * sizeof(float); }
};

/// A grid over box lo..hi at spacing D, filled by f (C channels) at every
/// node whose distance to the surface is below `band` (0 elsewhere: never
/// read); `filled` counts those nodes.
Grid buildGrid(V3 lo, V3 hi, double D, int C, const std::function<void(V3, float*)>& f, const Shape& s, double band,
               long* filled = nullptr) {
    Grid g;
    // nodes off the fluid lattice (a node on a test point would read exact)
    g.o = {lo.x - 0.63 * D, lo.y - 0.39 * D, lo.z - 0.77 * D};
    g.D = D;
    g.C = C;
    g.n[0] = int(std::ceil((hi.x - lo.x) / D)) + 3;
    g.n[1] = int(std::ceil((hi.y - lo.y) / D)) + 3;
    g.n[2] = int(std::ceil((hi.z - lo.z) / D)) + 3;
    g.v.assign(std::size_t(g.n[0]) * g.n[1] * g.n[2] * C, 0.f);
    std::vector<long> count(std::size_t(g.n[2]), 0);
    tbb::parallel_for(0, g.n[2], [&](int l) {
        for (int j = 0; j < g.n[1]; ++j)
            for (int i = 0; i < g.n[0]; ++i) {
                const V3 x{g.o.x + i * D, g.o.y + j * D, g.o.z + l * D};
                if (std::fabs(s.phi(x)) > band) continue;
                f(x, g.at(i, j, l));
                ++count[std::size_t(l)];
            }
    });
    if (filled) {
        *filled = 0;
        for (long c : count) *filled += c;
    }
    return g;
}

/// The density map (I and its gradient) and the volume map (phi and V_B)
/// of shape s over lo..hi at spacing D, filled within the band h + 2 D.
Grid buildDensityMap(V3 lo, V3 hi, double D, const Shape& s, const Cubic& k, const BallRule& rule,
                     long* nodes = nullptr) {
    return buildGrid(
        lo, hi, D, 4,
        [&](V3 x, float* o) {
            V3 g;
            o[0] = float(densityIntegral(s, k, rule, x, g));
            o[1] = float(g.x), o[2] = float(g.y), o[3] = float(g.z);
        },
        s, k.h + 2 * D, nodes);
}
Grid buildVolumeMap(V3 lo, V3 hi, double D, const Shape& s, const Cubic& k, const BallRule& rule,
                    long* nodes = nullptr) {
    return buildGrid(
        lo, hi, D, 2,
        [&](V3 x, float* o) {
            o[0] = float(s.phi(x));
            o[1] = float(volumeIntegral(s, k, rule, x));
        },
        s, k.h + 2 * D, nodes);
}

struct Errors {
    double rms = 0, max = 0, totalRms = 0, totalMax = 0, grms = 0, gmax = 0;
    long points = 0;
};
struct Accum {
    double s2 = 0, t2 = 0, g2 = 0;
    Errors e;
    /// err: the term against the solid's integral; total: fluid lattice sum
    /// + term - 1 (the density a particle of the lattice sees, in rho0);
    /// gerr: the gradient's error, relative.
    void add(double err, double total, double gerr) {
        s2 += err * err;
        t2 += total * total;
        g2 += gerr * gerr;
        e.max = std::max(e.max, std::fabs(err));
        e.totalMax = std::max(e.totalMax, std::fabs(total));
        e.gmax = std::max(e.gmax, gerr);
        ++e.points;
    }
    Errors done() {
        const double n = e.points ? double(e.points) : 1.0;
        e.rms = std::sqrt(s2 / n);
        e.totalRms = std::sqrt(t2 / n);
        e.grms = std::sqrt(g2 / n);
        return e;
    }
};

struct CaseResult {
    Errors samples, densityMap[2], volumeMap[2], quadrature;
    double samplesPerPoint = 0;
};

/// One case: the fluid lattice points within h of the surface (outside the
/// solid) inside `lo..hi`, each model's term against the closed form.
CaseResult runCase(const Shape& s, V3 lo, V3 hi, double spacing, const Cubic& k, const BallRule& rule) {
    CaseResult out;
    const double h = k.h, r = 0.5 * spacing;
    // the solver's samples over a domain whose lattice is the fluid's
    SimParams p;
    p.particleSpacing = float(spacing);
    const double pad = 3 * h;
    p.domain.min[0] = float(lo.x - pad), p.domain.min[1] = float(lo.y - pad), p.domain.min[2] = float(lo.z - pad);
    p.domain.max[0] = float(hi.x + pad), p.domain.max[1] = float(hi.y + pad), p.domain.max[2] = float(hi.z + pad);
    // snap the domain's corner to the lattice origin 0 (points at (k + 1/2) s)
    for (int a = 0; a < 3; ++a) p.domain.min[a] = float(std::floor(p.domain.min[a] / spacing) * spacing);
    Box3 sb = p.domain;
    ColliderParams c;
    c.shape = std::make_shared<AnalyticField>(s, sb);
    p.scene.colliders.push_back(c);
    const BoundarySamples b = sampleColliderBoundaries(p);
    // the lattice volume the solvers give a sample (DFSPH: 1 / sum_lattice W)
    double latticeSum = 0;
    for (int a = -3; a <= 3; ++a)
        for (int bb = -3; bb <= 3; ++bb)
            for (int e = -3; e <= 3; ++e) latticeSum += k.W(spacing * std::sqrt(double(a * a + bb * bb + e * e)));
    const double V0 = 1.0 / latticeSum;
    // test points: fluid lattice points with 0 < phi < h
    std::vector<V3> pts;
    auto lat = [&](double v) { return std::floor(v / spacing); };
    for (double z = (lat(lo.z) + 0.5) * spacing; z < hi.z; z += spacing)
        for (double y = (lat(lo.y) + 0.5) * spacing; y < hi.y; y += spacing)
            for (double x = (lat(lo.x) + 0.5) * spacing; x < hi.x; x += spacing) {
                const double ph = s.phi({x, y, z});
                if (ph > 0 && ph < h) pts.push_back({x, y, z});
            }
    // gradient scale: |dI/dd| at the surface of a plane
    const double gScale = simpson([&](double rr) { return k.W(rr) * 2 * kPi * rr; }, 0, h);
    // maps over the points' box grown by h
    const V3 glo{lo.x - h, lo.y - h, lo.z - h}, ghi{hi.x + h, hi.y + h, hi.z + h};
    Grid dmap[2], vmap[2];
    for (int q = 0; q < 2; ++q) {
        const double D = q == 0 ? spacing : 0.5 * spacing;
        dmap[q] = buildDensityMap(glo, ghi, D, s, k, rule);
        vmap[q] = buildVolumeMap(glo, ghi, D, s, k, rule);
    }
    // the fluid: every lattice point outside the solid (phi > 0) near the points
    std::vector<V3> fluid;
    for (double z = (lat(lo.z - h) + 0.5) * spacing; z < hi.z + h; z += spacing)
        for (double y = (lat(lo.y - h) + 0.5) * spacing; y < hi.y + h; y += spacing)
            for (double x = (lat(lo.x - h) + 0.5) * spacing; x < hi.x + h; x += spacing)
                if (s.phi({x, y, z}) > 0) fluid.push_back({x, y, z});
    Accum as, ad[2], av[2], aq;
    double samplesSeen = 0;
    for (const V3& x : pts) {
        const double I = s.exactI(x);
        const V3 gI = s.exactGradI(x);
        double F = 0;  // the fluid lattice's own sum
        for (const V3& y : fluid) F += V0 * k.W(norm(x - y));
        // samples
        double B = 0;
        V3 gB;
        for (std::size_t u = 0; u < b.rx.size(); ++u) {
            const V3 d = x - V3{b.rx[u], b.ry[u], b.rz[u]};
            const double rr = norm(d);
            if (rr >= h) continue;
            samplesSeen += 1;
            const double V = V0 * b.rfrac[u];
            B += V * k.W(rr);
            if (rr > 0) gB = gB + (V * k.dW(rr) / rr) * d;
        }
        as.add(B - I, F + B - 1, norm(gB - gI) / gScale);
        // the quadrature itself (the maps' node rule) at the point
        V3 gq;
        const double Iq = densityIntegral(s, k, rule, x, gq);
        aq.add(Iq - I, 0, norm(gq - gI) / gScale);
        for (int q = 0; q < 2; ++q) {
            const double D = dmap[q].sample(x, 0);
            const V3 gD{dmap[q].sample(x, 1), dmap[q].sample(x, 2), dmap[q].sample(x, 3)};
            ad[q].add(D - I, F + D - 1, norm(gD - gI) / gScale);
            // volume map: V_B W(x - x_b), gradient V_B grad W(x - x_b)
            const double VB = vmap[q].sample(x, 1);
            const V3 n = s.normal(x);
            const double dist = std::max(s.phi(x) + 0.5 * r, 2 * r);
            const V3 d = dist * n;  // x - x_b
            const double rr = norm(d);
            const double VT = VB * k.W(rr);
            const V3 gV = rr > 0 ? (VB * k.dW(rr) / rr) * d : V3{};
            av[q].add(VT - I, F + VT - 1, norm(gV - gI) / gScale);
        }
    }
    out.samples = as.done();
    out.quadrature = aq.done();
    for (int q = 0; q < 2; ++q) out.densityMap[q] = ad[q].done(), out.volumeMap[q] = av[q].done();
    out.samplesPerPoint = pts.empty() ? 0 : samplesSeen / double(pts.size());
    return out;
}

void printCase(const char* name, const CaseResult& c) {
    auto row = [&](const char* model, const Errors& e) {
        std::printf("| %s | %s | %.2f / %.2f | %.2f / %.2f | %.1f / %.1f |\n", name, model, 100 * e.rms, 100 * e.max,
                    100 * e.totalRms, 100 * e.totalMax, 100 * e.grms, 100 * e.gmax);
    };
    row("samples", c.samples);
    row("density map D = s", c.densityMap[0]);
    row("density map D = s/2", c.densityMap[1]);
    row("volume map D = s", c.volumeMap[0]);
    row("volume map D = s/2", c.volumeMap[1]);
    std::printf("|  | (%ld points; %.1f samples within h of each; the maps' node rule at the points: %.3f / %.3f %%, "
                "gradient %.2f / %.2f %%) | | | |\n",
                c.samples.points, c.samplesPerPoint, 100 * c.quadrature.rms, 100 * c.quadrature.max,
                100 * c.quadrature.grms, 100 * c.quadrature.gmax);
}
/// Memory, build and query cost on the torus of configs/torus_box.yaml
/// (R 0.25 m, r 0.08 m, spacing 0.0135 m; untilted, analytic distance).
void torusCosts(int reps) {
    const double s0 = 0.0135, h = 2 * s0, R = 0.25, rr = 0.08;
    const Cubic k(h);
    const BallRule rule(h, 12);
    const V3 c{0.5, 0.3, 0.5};
    Shape t;
    t.phi = [=](V3 x) {
        const V3 d = x - c;
        const double q = std::hypot(d.x, d.z) - R;
        return std::hypot(q, d.y) - rr;
    };
    t.normal = [=](V3 x) {
        const V3 d = x - c;
        const double a = std::hypot(d.x, d.z);
        const V3 ring{c.x + R * d.x / a, c.y, c.z + R * d.z / a};
        const V3 n = x - ring;
        return (1 / norm(n)) * n;
    };
    std::printf("\ntorus of configs/torus_box.yaml (R %.2f m, r %.2f m, spacing %.4g m, h %.4g m), analytic distance:\n",
                R, rr, s0, h);
    SimParams p;
    p.particleSpacing = float(s0);
    p.domain.max[0] = p.domain.max[1] = p.domain.max[2] = 1.f;
    ColliderParams col;
    Box3 tb;
    tb.min[0] = float(c.x - R - rr), tb.min[1] = float(c.y - rr), tb.min[2] = float(c.z - R - rr);
    tb.max[0] = float(c.x + R + rr), tb.max[1] = float(c.y + rr), tb.max[2] = float(c.z + R + rr);
    col.shape = std::make_shared<AnalyticField>(t, tb);
    p.scene.colliders.push_back(col);
    auto t0 = Clock::now();
    const BoundarySamples b = sampleColliderBoundaries(p);
    const double sampleBuild = seconds(t0);
    // per sample in the solver: rest position and share (16 B), collider (2),
    // world position, velocity, share and pressure (32)
    const double sampleBytes = double(b.rx.size()) * 50;
    long lattice = 1;
    for (int a = 0; a < 3; ++a) lattice *= long(std::ceil((tb.max[a] - tb.min[a] + s0) / s0)) + 1;
    std::printf("| model | entries | memory | build (2 threads) | distance queries |\n|---|---|---|---|---|\n");
    std::printf("| samples | %zu samples | %.2f MB | %.3f s | %ld (one per lattice point of the bounds) |\n", b.rx.size(),
                sampleBytes / 1e6, sampleBuild, lattice);
    const V3 lo{tb.min[0], tb.min[1], tb.min[2]}, hi{tb.max[0], tb.max[1], tb.max[2]};
    Grid dmaps[2], vmaps[2];
    for (int q = 0; q < 2; ++q) {
        const double D = q == 0 ? s0 : 0.5 * s0;
        long nodes = 0;
        t0 = Clock::now();
        dmaps[q] = buildDensityMap(lo, hi, D, t, k, rule, &nodes);
        const double dt = seconds(t0);
        std::printf("| density map D = %s | %ld nodes in the band (of %zu) | %.2f MB dense, %.2f MB the band's | %.2f s | "
                    "%.3g (%zu per node) |\n",
                    q ? "s/2" : "s", nodes, dmaps[q].v.size() / 4, dmaps[q].bytes() / 1e6, nodes * 16 / 1e6, dt,
                    double(nodes) * double(rule.xi.size()), rule.xi.size());
        t0 = Clock::now();
        vmaps[q] = buildVolumeMap(lo, hi, D, t, k, rule, &nodes);
        std::printf("| volume map D = %s | %ld nodes | %.2f MB dense, %.2f MB the band's | %.2f s | %.3g |\n",
                    q ? "s/2" : "s", nodes, vmaps[q].bytes() / 1e6, nodes * 8 / 1e6, seconds(t0),
                    double(nodes) * double(rule.xi.size()));
    }
    // query cost: fluid lattice points within h outside the torus
    std::vector<V3> pts;
    for (double z = 0.5 * s0; z < 1; z += s0)
        for (double y = 0.5 * s0; y < 1; y += s0)
            for (double x = 0.5 * s0; x < 1; x += s0) {
                const double ph = t.phi({x, y, z});
                if (ph > 0 && ph < h) pts.push_back({x, y, z});
            }
    // each point's samples within h, as the solver records them
    std::vector<std::vector<uint32_t>> near(pts.size());
    tbb::parallel_for(std::size_t(0), pts.size(), [&](std::size_t i) {
        for (std::size_t u = 0; u < b.rx.size(); ++u)
            if (norm(pts[i] - V3{b.rx[u], b.ry[u], b.rz[u]}) < h) near[i].push_back(uint32_t(u));
    });
    double entries = 0;
    for (const auto& v : near) entries += double(v.size());
    const CubicKernel ck(h);
    const float V0 = float(s0 * s0 * s0);
    volatile float sink = 0;
    t0 = Clock::now();
    for (int rep = 0; rep < reps; ++rep)
        for (std::size_t i = 0; i < pts.size(); ++i) {
            const float xi = float(pts[i].x), yi = float(pts[i].y), zi = float(pts[i].z);
            float rho = 0, gx = 0, gy = 0, gz = 0;
            for (uint32_t u : near[i]) {
                const float dx = xi - b.rx[u], dy = yi - b.ry[u], dz = zi - b.rz[u];
                const float r = std::sqrt(dx * dx + dy * dy + dz * dz);
                const float V = V0 * b.rfrac[u];
                rho += V * ck.W(r);
                const float d = V * ck.dWdrOverR(r);
                gx += d * dx, gy += d * dy, gz += d * dz;
            }
            sink = sink + rho + gx + gy + gz;
        }
    const double nsSamples = seconds(t0) / (double(reps) * pts.size()) * 1e9;
    t0 = Clock::now();
    for (int rep = 0; rep < reps; ++rep)
        for (const V3& x : pts)
            sink = sink + float(dmaps[1].sample(x, 0) + dmaps[1].sample(x, 1) + dmaps[1].sample(x, 2) +
                                dmaps[1].sample(x, 3));
    const double nsDensity = seconds(t0) / (double(reps) * pts.size()) * 1e9;
    t0 = Clock::now();
    for (int rep = 0; rep < reps; ++rep)
        for (const V3& x : pts) {
            const double ph = vmaps[1].sample(x, 0), VB = vmaps[1].sample(x, 1);
            const V3 n = t.normal(x);
            const double d = std::max(ph + 0.25 * s0, s0);
            sink = sink + float(VB * k.W(d)) + float(VB * k.dW(d) * n.x);
        }
    const double nsVolume = seconds(t0) / (double(reps) * pts.size()) * 1e9;
    std::printf("\nquery, one thread, the %zu fluid lattice points within h outside the torus (density term and "
                "gradient, %d repetitions): samples %.1f ns per point (%.1f samples each, the solver's recorded "
                "entries per pass), density map %.1f ns (four trilinear channels: one entry per pass), volume map "
                "%.1f ns (two channels, the analytic normal, one kernel: one entry per pass)\n",
                pts.size(), reps, nsSamples, entries / double(pts.size()), nsDensity, nsVolume);
}
} // namespace

int main(int argc, char** argv) {
    double spacing = 0.01;
    int reps = 20;
    for (int a = 1; a < argc; ++a) {
        if (!std::strcmp(argv[a], "--spacing") && a + 1 < argc) spacing = std::atof(argv[++a]);
        else if (!std::strcmp(argv[a], "--reps") && a + 1 < argc) reps = std::atoi(argv[++a]);
        else {
            std::fprintf(stderr, "usage: boundary_models [--spacing S] [--reps N]\n");
            return 2;
        }
    }
    if (!(spacing > 0) || reps < 1) {
        std::fprintf(stderr, "usage: boundary_models [--spacing S] [--reps N]\n");
        return 2;
    }
    const double h = 2 * spacing;
    const Cubic k(h);
    const BallRule rule(h, 12);
    std::printf("boundary models, spacing %.4g m, h = 2 s, cubic spline; node rule: %zu points per node\n", spacing,
                rule.xi.size());
    std::printf("over the fluid lattice points within h of the surface (RMS / max): the boundary term against the "
                "solid's kernel integral I, in %% of rho0; the density such a point sees on the lattice (fluid points "
                "outside the solid + the term - rho0), in %% of rho0; the term's gradient against grad I, in %% of "
                "|grad I| at a flat surface\n\n");
    std::printf("| case | model | term - I %% | lattice density - rho0 %% | gradient %% |\n");
    std::printf("|---|---|---|---|---|\n");
    const double L = 3 * h;
    // planes: axis-aligned at 4 offsets, tilted 17 and 45 degrees
    for (double off : {0.0, 0.25, 0.5, 0.75}) {
        const Shape s = plane({0, 1, 0}, off * spacing, k);
        char name[64];
        std::snprintf(name, sizeof name, "plane, aligned, offset %.2f s", off);
        printCase(name, runCase(s, {-L, 0, -L}, {L, h, L}, spacing, k, rule));
    }
    for (double deg : {17.0, 45.0}) {
        const double t = deg * kPi / 180;
        const V3 n{std::sin(t) * std::cos(0.3), std::cos(t), std::sin(t) * std::sin(0.3)};
        const Shape s = plane(n, 0.37 * spacing, k);
        char name[64];
        std::snprintf(name, sizeof name, "plane, tilted %.0f deg", deg);
        printCase(name, runCase(s, {-L, -L, -L}, {L, L, L}, spacing, k, rule));
    }
    for (bool cavity : {false, true}) {
        const double R = 3 * h;
        const V3 c{0.123 * spacing, 0.311 * spacing, 0.077 * spacing};
        const Shape s = sphere(c, R, cavity, k);
        const double e = R + h;
        printCase(cavity ? "spherical cavity, R = 3h" : "sphere, R = 3h",
                  runCase(s, {c.x - e, c.y - e, c.z - e}, {c.x + e, c.y + e, c.z + e}, spacing, k, rule));
    }
    // The volume map on a flat wall: where its term equals the solid's
    // integral (the distance at which a particle is in balance there).
    {
        const Shape s = plane({0, 1, 0}, 0, k);
        const double r = 0.5 * spacing;
        std::printf("\nvolume map on a flat wall (its node rule, no grid), term / I by distance d:\n");
        double last = 0, prevD = 0, cross = -1;
        for (int u = 1; u <= 20; ++u) {
            const double d = u * h / 20;
            const V3 x{0, d, 0};
            const double T = volumeIntegral(s, k, rule, x) * k.W(std::max(d + 0.5 * r, 2 * r));
            const double I = s.exactI(x), diff = T - I;
            if (u % 2 == 0) std::printf("  d = %.2f s: term %.4f, I %.4f\n", d / spacing, T, I);
            if (cross < 0 && u > 1 && last > 0 && diff <= 0) cross = prevD + (d - prevD) * last / (last - diff);
            last = diff, prevD = d;
        }
        if (cross >= 0) std::printf("  term = I at d = %.2f s (the samples and the density map: every d)\n", cross / spacing);
        else std::printf("  term > I at every d < h\n");
    }
    torusCosts(reps);
    return 0;
}
