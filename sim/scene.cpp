#include "scene.h"

#include "neighbor_grid.h"
#include "sim_params.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>

namespace sphfx {

namespace {

constexpr std::size_t kGrain = 1024;
constexpr float kInf = std::numeric_limits<float>::infinity();

float dot3(const float a[3], const float b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/// Uniform in [0, 1) from the top 24 bits.
float unit(uint64_t& state) {
    state = splitmix64(state);
    return float(state >> 40) * (1.f / 16777216.f);
}

Box3 worldBounds(const Box3& local, const Pose& a, const Pose& b, float grow) {
    Box3 w;
    for (int k = 0; k < 3; ++k) {
        w.min[k] = kInf;
        w.max[k] = -kInf;
    }
    for (const Pose* pose : {&a, &b})
        for (int c = 0; c < 8; ++c) {
            const float l[3] = {c & 1 ? local.max[0] : local.min[0], c & 2 ? local.max[1] : local.min[1],
                                c & 4 ? local.max[2] : local.min[2]};
            float x[3];
            pose->toWorld(l, x);
            for (int k = 0; k < 3; ++k) {
                w.min[k] = std::min(w.min[k], x[k] - grow);
                w.max[k] = std::max(w.max[k], x[k] + grow);
            }
        }
    return w;
}


} // namespace

uint64_t splitmix64(uint64_t x) {
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
}

// ---------------------------------------------------------------- poses

void eulerDegreesToMatrix(const float deg[3], float R[3][3]) {
    const double k = std::numbers::pi / 180.0;
    const double cx = std::cos(deg[0] * k), sx = std::sin(deg[0] * k);
    const double cy = std::cos(deg[1] * k), sy = std::sin(deg[1] * k);
    const double cz = std::cos(deg[2] * k), sz = std::sin(deg[2] * k);
    // Rz * Ry * Rx
    const double m[3][3] = {{cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx},
                            {sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx},
                            {-sy, cy * sx, cy * cx}};
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) R[i][j] = float(m[i][j]);
}

void Pose::rotateToWorld(const float l[3], float w[3]) const {
    for (int i = 0; i < 3; ++i) w[i] = R[i][0] * l[0] + R[i][1] * l[1] + R[i][2] * l[2];
}

void Pose::toWorld(const float l[3], float w[3]) const {
    const float d[3] = {l[0] - pivot[0], l[1] - pivot[1], l[2] - pivot[2]};
    rotateToWorld(d, w);
    for (int i = 0; i < 3; ++i) w[i] += pivot[i] + translate[i];
}

void Pose::toLocal(const float w[3], float l[3]) const {
    const float d[3] = {w[0] - pivot[0] - translate[0], w[1] - pivot[1] - translate[1], w[2] - pivot[2] - translate[2]};
    for (int i = 0; i < 3; ++i) l[i] = R[0][i] * d[0] + R[1][i] * d[1] + R[2][i] * d[2] + pivot[i];
}

Pose RigidMotion::at(double t) const {
    Pose p;
    for (int k = 0; k < 3; ++k) p.pivot[k] = pivot[k];
    if (!translate.empty()) {
        const auto tr = translate.at(t);
        for (int k = 0; k < 3; ++k) p.translate[k] = tr[k];
    }
    if (!rotateDegrees.empty()) {
        const auto r = rotateDegrees.at(t);
        eulerDegreesToMatrix(r.data(), p.R);
    }
    return p;
}

// ---------------------------------------------------------------- shapes

namespace {
class SphereQuery final : public ShapeQuery {
public:
    SphereQuery(const std::array<float, 3>& c, float r) : c_(c), r_(r) {}
    float distance(const float p[3]) override {
        const float d[3] = {p[0] - c_[0], p[1] - c_[1], p[2] - c_[2]};
        return std::sqrt(dot3(d, d)) - r_;
    }
    void normal(const float p[3], float n[3]) override {
        const float d[3] = {p[0] - c_[0], p[1] - c_[1], p[2] - c_[2]};
        const float l = std::sqrt(dot3(d, d));
        for (int k = 0; k < 3; ++k) n[k] = l > 0 ? d[k] / l : 0.f;
    }

private:
    std::array<float, 3> c_;
    float r_;
};

class WindingQuery final : public ShapeQuery {
public:
    explicit WindingQuery(const WindingNumberField& f) : f_(f) {}
    float distance(const float p[3]) override { return f_.windingNumber(p) > 0.5 ? -1.f : 1.f; }
    void normal(const float*, float n[3]) override { n[0] = n[1] = n[2] = 0.f; }

private:
    const WindingNumberField& f_;
};
} // namespace

std::unique_ptr<ShapeQuery> SphereField::query() const { return std::make_unique<SphereQuery>(c_, r_); }

Box3 SphereField::bounds() const {
    Box3 b;
    for (int k = 0; k < 3; ++k) {
        b.min[k] = c_[k] - r_;
        b.max[k] = c_[k] + r_;
    }
    return b;
}

WindingNumberField::WindingNumberField(TriangleMesh mesh) : mesh_(std::move(mesh)), bounds_(boundsOf(mesh_)) {}

std::unique_ptr<ShapeQuery> WindingNumberField::query() const { return std::make_unique<WindingQuery>(*this); }

double WindingNumberField::windingNumber(const float p[3]) const {
    // Sum of signed solid angles (Van Oosterom & Strackee 1983) / 4 pi.
    double sum = 0;
    for (const auto& t : mesh_.triangles) {
        double a[3], b[3], c[3];
        for (int k = 0; k < 3; ++k) {
            a[k] = double(mesh_.vertices[t[0]][k]) - p[k];
            b[k] = double(mesh_.vertices[t[1]][k]) - p[k];
            c[k] = double(mesh_.vertices[t[2]][k]) - p[k];
        }
        auto len = [](const double v[3]) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); };
        auto dot = [](const double u[3], const double v[3]) { return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]; };
        const double la = len(a), lb = len(b), lc = len(c);
        const double det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
                           a[2] * (b[0] * c[1] - b[1] * c[0]);
        const double den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
        sum += 2.0 * std::atan2(det, den);
    }
    return sum / (4.0 * std::numbers::pi);
}

// ---------------------------------------------------------------- params

uint64_t EmitterParams::emittedBy(double t) const {
    if (!(rate > 0) || t <= startSeconds) return 0;
    const double te = std::min(t, endSeconds);
    // The relative epsilon makes an exact count (rate * duration an
    // integer) land on that integer despite rounding of frame times.
    return uint64_t(std::floor((te - startSeconds) * rate * (1 + 1e-12) + 1e-9));
}

bool ForceParams::isZero() const {
    switch (kind) {
    case Kind::Acceleration: return vector.empty() || vector.alwaysZero();
    case Kind::Wind: return strength.empty() || strength.alwaysZero();
    case Kind::Vortex: return (strength.empty() || strength.alwaysZero()) && inward == 0.f && lift == 0.f;
    }
    return true;
}

// ---------------------------------------------------------------- dynamics

bool carriesDeathTimes(const SceneParams& scene) {
    return std::any_of(scene.emitters.begin(), scene.emitters.end(),
                       [](const EmitterParams& e) { return e.rate > 0 && e.lifetime > 0; });
}

SceneDynamics::SceneDynamics(const SimParams& params)
    : gravity_{params.gravity[0], params.gravity[1], params.gravity[2]},
      domain_(params.domain),
      open_(params.scene.openFaces),
      // s/4, below where the collider's boundary samples hold a particle at
      // rest (s/2, the lattice's distance): with s/2 the projection caught
      // the particles resting against a wall every substep (316 of 1,200
      // per substep in Dfsph.ColliderTankKeepsTheColumnIncompressible's
      // tank), and its kicks put the DFSPH column's layer pressures ~120 Pa
      // over rho0 g d (README, Colliders).
      margin_(0.25f * params.particleSpacing),
      multiFluid_(params.fluids.size() > 1) {
    colliderCount_ = params.scene.colliders.size();
    for (std::size_t ci = 0; ci < params.scene.colliders.size(); ++ci) {
        const ColliderParams& c = params.scene.colliders[ci];
        if (!c.shape) continue;
        Collider k{c, c.shape->bounds(), ci};
        for (int a = 0; a < 3; ++a) {
            k.bounds.min[a] -= margin_;
            k.bounds.max[a] += margin_;
        }
        colliders_.push_back(std::move(k));
    }
    deathTimes_ = carriesDeathTimes(params.scene);
    for (std::size_t ei = 0; ei < params.scene.emitters.size(); ++ei) {
        const EmitterParams& e = params.scene.emitters[ei];
        if (!(e.rate > 0)) continue;  // emits nothing: costs nothing
        emitters_.push_back(e);
        emitterIndex_.push_back(uint32_t(ei));
        std::vector<double> cdf;
        if (e.shape == EmitterParams::Shape::Mesh && e.mesh) {
            double acc = 0;
            for (const auto& t : e.mesh->triangles) {
                const auto &a = e.mesh->vertices[t[0]], &b = e.mesh->vertices[t[1]], &c = e.mesh->vertices[t[2]];
                const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
                const double x = u[1] * v[2] - u[2] * v[1], y = u[2] * v[0] - u[0] * v[2], z = u[0] * v[1] - u[1] * v[0];
                acc += 0.5 * std::sqrt(x * x + y * y + z * z);
                cdf.push_back(acc);
            }
        }
        emitterCdf_.push_back(std::move(cdf));
        // A disc whose stream leaves it emits on a lattice of the spacing
        // (point k mod N of the disc, N its points): consecutive particles
        // of one point leave it |v.n| N / rate apart, one spacing at the
        // rate the disc holds (check warns above it). Random points on the
        // disc put pairs at any distance down to zero, and the stream blew
        // apart (a 2,500/s disc at 2 cm under either solver: 8.5-34 m/s
        // within 0.13 s from 1 m/s; README, Scenes, Emitters). A disc with no
        // normal speed keeps random points: its lattice would put each
        // particle onto the one before.
        emitterLattice_.push_back(emitterLattice(e, params.particleSpacing));
    }
    for (const auto& f : params.scene.forces) {
        if (f.isZero()) continue;
        (f.kind == ForceParams::Kind::Acceleration ? accelForces_ : fieldForces_).push_back(f);
    }
}


std::array<float, 3> SceneDynamics::uniformAcceleration(double t) const {
    std::array<float, 3> a = gravity_;
    for (const auto& f : accelForces_) {
        const auto v = f.vector.at(t);
        for (int k = 0; k < 3; ++k) a[k] += v[k];
    }
    return a;
}

void SceneDynamics::addFieldAccelerations(const ParticleFrame& p, double t, float* ax, float* ay, float* az) const {
    if (fieldForces_.empty()) return;
    for (const auto& f : fieldForces_) {
        const float s = f.strength.empty() ? 0.f : f.strength.at(t)[0];
        if (f.kind == ForceParams::Kind::Wind) {
            const auto u0 = f.vector.empty() ? std::array<float, 3>{} : f.vector.at(t);
            const float A = f.turbulence;
            const float kk = float(2 * std::numbers::pi) / f.turbulenceScale;
            const float ph = float(2 * std::numbers::pi * t / f.turbulencePeriod);
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, p.size(), kGrain), [&](const auto& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    float u[3] = {u0[0], u0[1], u0[2]};
                    if (A != 0.f) {  // ABC flow: divergence-free, each component independent of its own axis
                        const float x = kk * p.px[i], y = kk * p.py[i], z = kk * p.pz[i];
                        u[0] += A * (std::sin(z + ph) + std::cos(y + ph));
                        u[1] += A * (std::sin(x + ph) + std::cos(z + ph));
                        u[2] += A * (std::sin(y + ph) + std::cos(x + ph));
                    }
                    ax[i] += s * (u[0] - p.vx[i]);
                    ay[i] += s * (u[1] - p.vy[i]);
                    az[i] += s * (u[2] - p.vz[i]);
                }
            });
        } else {  // vortex
            const float R = f.radius;
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, p.size(), kGrain), [&](const auto& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    const float d[3] = {p.px[i] - f.center[0], p.py[i] - f.center[1], p.pz[i] - f.center[2]};
                    const float along = dot3(d, f.axis.data());
                    const float rad[3] = {d[0] - along * f.axis[0], d[1] - along * f.axis[1], d[2] - along * f.axis[2]};
                    const float rho = std::sqrt(dot3(rad, rad));
                    const float fall = rho < R ? 1.f : rho < 2 * R ? (2 * R - rho) / R : 0.f;
                    if (fall == 0.f || rho == 0.f) continue;
                    const float e[3] = {rad[0] / rho, rad[1] / rho, rad[2] / rho};
                    const float tan[3] = {f.axis[1] * e[2] - f.axis[2] * e[1], f.axis[2] * e[0] - f.axis[0] * e[2],
                                          f.axis[0] * e[1] - f.axis[1] * e[0]};
                    ax[i] += fall * (s * tan[0] - f.inward * e[0] + f.lift * f.axis[0]);
                    ay[i] += fall * (s * tan[1] - f.inward * e[1] + f.lift * f.axis[1]);
                    az[i] += fall * (s * tan[2] - f.inward * e[2] + f.lift * f.axis[2]);
                }
            });
        }
    }
}

uint64_t SceneDynamics::collide(ParticleFrame& p, double t0, double t1) const {
    if (colliders_.empty() || p.empty()) return 0;
    const float dt = float(t1 - t0);
    const float m = margin_;
    uint64_t hits = 0;
    for (const Collider& c : colliders_) {
        const Pose pose0 = c.params.motion.at(t0), pose1 = c.params.motion.at(t1);
        const Box3 wb = worldBounds(c.bounds, pose0, pose1, 0.f);
        const float e = c.params.restitution, mu = c.params.friction;
        const float band = c.params.shape->band();
        hits += tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, p.size(), kGrain), uint64_t(0),
            [&](const auto& r, uint64_t h) {
                std::unique_ptr<ShapeQuery> q;
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    const float x1[3] = {p.px[i], p.py[i], p.pz[i]};
                    const float v[3] = {p.vx[i], p.vy[i], p.vz[i]};
                    const float x0[3] = {x1[0] - dt * v[0], x1[1] - dt * v[1], x1[2] - dt * v[2]};
                    bool outside = false;  // the path's box misses the collider's
                    for (int a = 0; a < 3; ++a)
                        outside = outside || std::max(x0[a], x1[a]) < wb.min[a] || std::min(x0[a], x1[a]) > wb.max[a];
                    if (outside) continue;
                    if (!q) q = c.params.shape->query();
                    float l0[3], l1[3];
                    pose0.toLocal(x0, l0);
                    pose1.toLocal(x1, l1);
                    const float d[3] = {l1[0] - l0[0], l1[1] - l0[1], l1[2] - l0[2]};
                    const float L = std::sqrt(dot3(d, d));
                    const float d1 = q->distance(l1);
                    // The distance is 1-Lipschitz: if the end is further than
                    // margin + L from the surface, so is the whole path
                    // (beyond the band d1 is clamped to it: then only if the
                    // band itself reaches that far).
                    if (d1 >= m + L && (d1 < band || band >= m + L)) continue;
                    // March the path (in the collider's frame) in steps of
                    // half the margin: a wall thinner than a step cannot be
                    // jumped. First sample closer than the margin = contact.
                    const int steps = c.params.sweptPath ? std::max(1, int(std::ceil(L / (0.5f * m)))) : 1;
                    float lc[3], dc = 0;
                    bool contact = false;
                    for (int k = 1; k <= steps && !contact; ++k) {
                        const float u = float(k) / float(steps);
                        for (int a = 0; a < 3; ++a) lc[a] = l0[a] + u * d[a];
                        dc = k == steps ? d1 : q->distance(lc);
                        contact = dc < m;
                    }
                    if (!contact) continue;
                    float n[3];
                    q->normal(lc, n);
                    if (dot3(n, n) == 0.f) {  // no gradient (deep inside): back along the path
                        for (int a = 0; a < 3; ++a) n[a] = L > 0 ? -d[a] / L : 0.f;
                        if (L == 0.f) n[1] = 1.f;
                    }
                    // Onto the margin (two Newton steps on the distance).
                    for (int it = 0; it < 2; ++it) {
                        for (int a = 0; a < 3; ++a) lc[a] += (m - dc) * n[a];
                        dc = q->distance(lc);
                        if (dc >= m) break;
                    }
                    float xc[3], xc0[3], nw[3];
                    pose1.toWorld(lc, xc);
                    pose0.toWorld(lc, xc0);
                    pose1.rotateToWorld(n, nw);
                    // Seed 3.4 with the collider's motion: in the collider's
                    // frame remove the approaching normal velocity (keep
                    // `restitution` of it, reversed) and apply Coulomb friction.
                    float u[3], vr[3];
                    for (int a = 0; a < 3; ++a) {
                        u[a] = dt > 0 ? (xc[a] - xc0[a]) / dt : 0.f;
                        vr[a] = v[a] - u[a];
                    }
                    const float vn = dot3(vr, nw);
                    if (vn < 0.f) {
                        float vt[3] = {vr[0] - vn * nw[0], vr[1] - vn * nw[1], vr[2] - vn * nw[2]};
                        const float vtl = std::sqrt(dot3(vt, vt));
                        const float keep = vtl > 0 ? std::max(0.f, 1.f - mu * (-vn) / vtl) : 0.f;
                        for (int a = 0; a < 3; ++a) vr[a] = keep * vt[a] - e * vn * nw[a];
                    }
                    p.px[i] = xc[0];
                    p.py[i] = xc[1];
                    p.pz[i] = xc[2];
                    p.vx[i] = u[0] + vr[0];
                    p.vy[i] = u[1] + vr[1];
                    p.vz[i] = u[2] + vr[2];
                    ++h;
                }
                return h;
            },
            std::plus<uint64_t>());
    }
    return hits;
}

std::vector<uint8_t> SceneDynamics::outsideColliders(const ParticleFrame& p, double t,
                                                     std::vector<uint64_t>* counts) const {
    std::vector<uint8_t> keep(p.size(), 1);
    if (counts) counts->assign(colliderCount_, 0);
    for (const Collider& c : colliders_) {
        const Pose pose = c.params.motion.at(t);
        const Box3 wb = worldBounds(c.bounds, pose, pose, 0.f);
        const uint64_t inside = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, p.size(), kGrain), uint64_t(0),
            [&](const auto& r, uint64_t n) {
                std::unique_ptr<ShapeQuery> q;
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    const float x[3] = {p.px[i], p.py[i], p.pz[i]};
                    bool in = true;
                    for (int a = 0; a < 3; ++a) in = in && x[a] >= wb.min[a] && x[a] <= wb.max[a];
                    if (!in) continue;
                    if (!q) q = c.params.shape->query();
                    float l[3];
                    pose.toLocal(x, l);
                    if (q->distance(l) < 0.f) keep[i] = 0, ++n;
                }
                return n;
            },
            std::plus<>());
        if (counts) (*counts)[c.index] = inside;
    }
    return keep;
}

uint64_t SceneDynamics::removeInsideColliders(ParticleFrame& p, double t) const {
    if (colliders_.empty() || p.empty()) return 0;
    const std::vector<uint8_t> keep = outsideColliders(p, t, nullptr);
    const uint64_t removed = uint64_t(std::count(keep.begin(), keep.end(), uint8_t(0)));
    if (removed) compactParticles(p, [&](std::size_t i) { return keep[i] != 0; });
    return removed;
}

std::vector<uint64_t> SceneDynamics::countInsideColliders(const ParticleFrame& p, double t) const {
    std::vector<uint64_t> counts;
    outsideColliders(p, t, &counts);
    return counts;
}

std::vector<std::array<float, 2>> emitterLattice(const EmitterParams& e, float s) {
    std::vector<std::array<float, 2>> lattice;
    if (e.shape != EmitterParams::Shape::Disc || e.normalSpeed() == 0.f || !(s > 0.f)) return lattice;
    const int m = int(std::floor(e.radius / s));
    for (int j = -m; j <= m; ++j)
        for (int i = -m; i <= m; ++i)
            if (float(i * i + j * j) * s * s <= e.radius * e.radius) lattice.push_back({i * s, j * s});
    return lattice;
}

uint64_t SceneDynamics::emit(ParticleFrame& p, double t0, double t1, uint32_t& nextId,
                             std::vector<uint32_t>* from) const {
    uint64_t added = 0;
    const bool death = needsDeathTimes();
    for (std::size_t e = 0; e < emitters_.size(); ++e) {
        const EmitterParams& em = emitters_[e];
        const uint64_t a = em.emittedBy(t0), b = em.emittedBy(t1);
        if (b <= a) continue;
        const std::size_t n = std::size_t(b - a);
        const std::size_t base = p.append(n, multiFluid_, em.fluid, death);
        if (from) from->insert(from->end(), n, emitterIndex_[e]);
        if (!p.pressure.empty() || base == 0) p.pressure.resize(base + n, 0.f);
        // An orthonormal basis of the disc.
        float t1v[3] = {0, 0, 0}, t2v[3];
        {
            const auto& nn = em.normal;
            if (std::fabs(nn[0]) < 0.9f) t1v[0] = 1; else t1v[1] = 1;
            const float d = t1v[0] * nn[0] + t1v[1] * nn[1] + t1v[2] * nn[2];
            for (int k = 0; k < 3; ++k) t1v[k] -= d * nn[k];
            const float l = std::sqrt(dot3(t1v, t1v));
            for (int k = 0; k < 3; ++k) t1v[k] /= l;
            t2v[0] = nn[1] * t1v[2] - nn[2] * t1v[1];
            t2v[1] = nn[2] * t1v[0] - nn[0] * t1v[2];
            t2v[2] = nn[0] * t1v[1] - nn[1] * t1v[0];
        }
        const std::vector<double>& cdf = emitterCdf_[e];
        for (std::size_t j = 0; j < n; ++j) {
            const uint64_t k = a + j;
            const double birth = em.startSeconds + double(k) / em.rate;
            // Counter-based: particle k of emitter e gets the same numbers
            // whenever (and in whichever run) it is emitted.
            uint64_t s = splitmix64(em.seed ^ (uint64_t(e + 1) << 48)) ^ (k * 0xd1342543de82ef95ull);
            float x[3] = {0, 0, 0};
            switch (em.shape) {
            case EmitterParams::Shape::Box:
                for (int c = 0; c < 3; ++c) x[c] = em.box.min[c] + unit(s) * (em.box.max[c] - em.box.min[c]);
                break;
            case EmitterParams::Shape::Disc: {
                const auto& lattice = emitterLattice_[e];
                if (!lattice.empty()) {
                    const uint64_t point = k % lattice.size();
                    const auto& uv = lattice[std::size_t(point)];
                    // Each point's particles are moved along the stream by
                    // the point's own phase (up to half its emission period
                    // earlier or later, the same for all of them): without
                    // it particles born together stay level and a falling
                    // stream, which stretches, parted into flat plates. A
                    // phase per particle (0.3.3-0.3.4: up to a quarter
                    // period) put one point's consecutive particles as
                    // close as half a spacing at the rate the disc holds;
                    // in a 5 m/s horizontal jet (no stretching) DFSPH flung
                    // those pairs apart at 120 m/s (README, Emitters).
                    uint64_t ps = splitmix64(em.seed ^ (uint64_t(e + 1) << 48) ^ 0x9e3779b97f4a7c15ull) ^
                                  (point * 0xd1342543de82ef95ull);
                    const float shift = (unit(ps) - 0.5f) * float(double(lattice.size()) / em.rate);
                    for (int c = 0; c < 3; ++c)
                        x[c] = em.center[c] + uv[0] * t1v[c] + uv[1] * t2v[c] + shift * em.velocity[c];
                    break;
                }
                const float r = em.radius * std::sqrt(unit(s)), th = float(2 * std::numbers::pi) * unit(s);
                for (int c = 0; c < 3; ++c)
                    x[c] = em.center[c] + r * (std::cos(th) * t1v[c] + std::sin(th) * t2v[c]);
                break;
            }
            case EmitterParams::Shape::Mesh: {
                const double pick = double(unit(s)) * cdf.back();
                const std::size_t tri = std::min<std::size_t>(
                    std::size_t(std::upper_bound(cdf.begin(), cdf.end(), pick) - cdf.begin()), cdf.size() - 1);
                const auto& T = em.mesh->triangles[tri];
                const float r1 = std::sqrt(unit(s)), r2 = unit(s);
                const float wa = 1 - r1, wb = r1 * (1 - r2), wc = r1 * r2;
                for (int c = 0; c < 3; ++c)
                    x[c] = wa * em.mesh->vertices[T[0]][c] + wb * em.mesh->vertices[T[1]][c] +
                           wc * em.mesh->vertices[T[2]][c];
                break;
            }
            }
            float v[3] = {em.velocity[0], em.velocity[1], em.velocity[2]};
            if (em.jitter > 0) {  // uniform in a ball: direction from a normalised cube sample, radius cbrt
                float d[3], l2 = 0;
                for (int c = 0; c < 3; ++c) {
                    d[c] = 2 * unit(s) - 1;
                    l2 += d[c] * d[c];
                }
                const float rr = em.jitter * std::cbrt(unit(s)) / std::sqrt(std::max(l2, 1e-12f));
                for (int c = 0; c < 3; ++c) v[c] += rr * d[c];
            }
            const float age = float(t1 - birth);
            const std::size_t i = base + j;
            p.px[i] = x[0] + age * v[0];
            p.py[i] = x[1] + age * v[1];
            p.pz[i] = x[2] + age * v[2];
            p.vx[i] = v[0];
            p.vy[i] = v[1];
            p.vz[i] = v[2];
            p.density[i] = 0.f;
            p.id[i] = nextId++;
            if (death && em.lifetime > 0) p.death[i] = float(birth + em.lifetime);
        }
        added += n;
    }
    return added;
}

void SceneDynamics::removeDead(ParticleFrame& p, double t, SceneCounts& c) const {
    const bool death = !p.death.empty();
    if ((!open_ && !death) || p.empty()) return;
    const float tf = float(t);
    const float* pos[3] = {p.px.data(), p.py.data(), p.pz.data()};
    auto outside = [&](std::size_t i) {
        bool out = false;
        for (int a = 0; a < 3; ++a) {
            out = out || ((open_ >> (2 * a)) & 1 && pos[a][i] < domain_.min[a]);
            out = out || ((open_ >> (2 * a + 1)) & 1 && pos[a][i] > domain_.max[a]);
        }
        return out;
    };
    auto expired = [&](std::size_t i) { return death && p.death[i] <= tf; };
    struct Count {
        uint64_t out = 0, expired = 0;
    };
    // Count first (nothing written: most substeps remove nothing), compact
    // only when something goes.
    const Count k = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, p.size(), kGrain), Count{},
        [&](const auto& r, Count k) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const bool out = outside(i);
                k.out += out;
                k.expired += !out && expired(i);
            }
            return k;
        },
        [](Count a, Count b) { return Count{a.out + b.out, a.expired + b.expired}; });
    c.removedOutside += k.out;
    c.removedExpired += k.expired;
    if (k.out + k.expired) compactParticles(p, [&](std::size_t i) { return !outside(i) && !expired(i); });
}

std::size_t fillShape(const FillSource& f, const Box3& domain, float spacing, uint8_t fluid, bool multiFluid,
                      ParticleFrame& out, uint32_t& nextId) {
    if (!f.shape) return 0;
    const Box3 b = f.shape->bounds();
    // Lattice sites of the domain-aligned lattice (domain.min + s/2 + i s) inside the bounds.
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
        const double o = double(domain.min[a]) + 0.5 * spacing;
        lo[a] = std::max(0, int(std::ceil((double(b.min[a]) - o) / spacing)));
        double top = double(b.max[a]);
        if (a == 1) top = std::min(top, double(f.levelY));
        top = std::min(top, double(domain.max[a]));
        hi[a] = int(std::floor((top - o) / spacing));
    }
    if (hi[0] < lo[0] || hi[1] < lo[1] || hi[2] < lo[2]) return 0;
    const int nx = hi[0] - lo[0] + 1, ny = hi[1] - lo[1] + 1, nz = hi[2] - lo[2] + 1;
    // Inside test per z-slab in parallel, then appended in lattice order.
    std::vector<std::vector<std::array<float, 3>>> slabs(static_cast<std::size_t>(nz));
    tbb::parallel_for(0, nz, [&](int kz) {
        auto q = f.shape->query();
        for (int ky = 0; ky < ny; ++ky)
            for (int kx = 0; kx < nx; ++kx) {
                const float x[3] = {float(domain.min[0] + (0.5 + lo[0] + kx) * spacing),
                                    float(domain.min[1] + (0.5 + lo[1] + ky) * spacing),
                                    float(domain.min[2] + (0.5 + lo[2] + kz) * spacing)};
                if (x[1] > f.levelY) continue;
                if (q->distance(x) < 0.f) slabs[std::size_t(kz)].push_back({x[0], x[1], x[2]});
            }
    });
    std::size_t count = 0;
    for (const auto& s : slabs) count += s.size();
    std::size_t i = out.append(count, multiFluid, fluid, !out.death.empty());
    for (const auto& s : slabs)
        for (const auto& x : s) {
            out.px[i] = x[0];
            out.py[i] = x[1];
            out.pz[i] = x[2];
            out.vx[i] = out.vy[i] = out.vz[i] = 0.f;
            out.density[i] = 0.f;
            out.id[i] = nextId++;
            ++i;
        }
    return count;
}

} // namespace sphfx
