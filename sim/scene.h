/// @file scene.h
/// @brief What a shot puts around the fluid: colliders, fill shapes,
/// emitters and force fields, as plain parameters, plus `SceneDynamics`,
/// which applies them inside any solver's step loop.
///
/// sim/ never sees a mesh file or a VDB grid: a collider or a fill shape is
/// a `ShapeField` (a signed distance, negative inside), implemented
/// elsewhere (surface/ builds one from a triangle mesh with OpenVDB) or here
/// (spheres, the winding number of a triangle soup). Every query object is
/// per thread, so nothing is shared and the result does not depend on the
/// thread count.
///
/// Only what a scene has costs anything: with no colliders, emitters or
/// force fields every hook returns before touching a particle.
#pragma once

#include "mesh.h"
#include "particles.h"

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace sphfx {

/// A piecewise-linear function of time (keyframes), N components. One key
/// is a constant. Times are seconds of simulated time.
template <int N>
struct Track {
    std::vector<double> times;
    std::vector<std::array<float, N>> values;

    static Track constant(const std::array<float, N>& v) { return Track{{0.0}, {v}}; }
    bool empty() const { return times.empty(); }
    bool animated() const { return times.size() > 1; }
    /// Zero at every key (so zero everywhere).
    bool alwaysZero() const {
        for (const auto& v : values)
            for (float c : v)
                if (c != 0.f) return false;
        return true;
    }
    std::array<float, N> at(double t) const {
        if (times.empty()) return {};
        if (t <= times.front()) return values.front();
        if (t >= times.back()) return values.back();
        std::size_t k = 1;
        while (times[k] < t) ++k;
        const double u = (t - times[k - 1]) / (times[k] - times[k - 1]);
        std::array<float, N> r;
        for (int c = 0; c < N; ++c) r[c] = float(values[k - 1][c] + u * (values[k][c] - values[k - 1][c]));
        return r;
    }
};

/// A rigid pose: world = R (local - pivot) + pivot + translate.
struct Pose {
    float R[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    float pivot[3] = {0, 0, 0};
    float translate[3] = {0, 0, 0};
    void toWorld(const float l[3], float w[3]) const;
    void toLocal(const float w[3], float l[3]) const;
    void rotateToWorld(const float l[3], float w[3]) const;
};

/// Rotation from Euler angles in degrees, applied X then Y then Z
/// (R = Rz Ry Rx), as Houdini's default rotate order reads them.
void eulerDegreesToMatrix(const float deg[3], float R[3][3]);

/// Keyframed rigid motion of an object relative to where its mesh was
/// placed: translate and Euler rotation (degrees) about a pivot.
struct RigidMotion {
    Track<3> translate;
    Track<3> rotateDegrees;
    std::array<float, 3> pivot{0, 0, 0};
    bool animated() const { return translate.animated() || rotateDegrees.animated(); }
    Pose at(double t) const;
};

/// Signed distance to a closed shape [m], negative inside, exact within
/// `band()` of the surface; further away only the sign is meaningful.
class ShapeQuery {
public:
    virtual ~ShapeQuery() = default;
    virtual float distance(const float p[3]) = 0;
    /// Unit outward normal at p (gradient of the distance); zero if unknown.
    virtual void normal(const float p[3], float n[3]) = 0;
};

/// A shape's field could not be built (out of memory, a library failure).
/// Fields are built before the first frame, so this is bad input (exit 2);
/// what() names the shot key and the file.
class GeometryError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

class ShapeField {
public:
    virtual ~ShapeField() = default;
    /// A query object for one thread (it may cache tree nodes).
    virtual std::unique_ptr<ShapeQuery> query() const = 0;
    /// Bounds of the shape itself (where distance can be < 0).
    virtual Box3 bounds() const = 0;
    /// Half-width of the band where distances are exact [m].
    virtual float band() const = 0;
    /// Memory held [bytes] (logs, `sphfx check`).
    virtual double bytes() const { return 0; }
};

/// An analytic sphere (built-in source shape, tests).
class SphereField final : public ShapeField {
public:
    SphereField(const std::array<float, 3>& c, float r) : c_(c), r_(r) {}
    std::unique_ptr<ShapeQuery> query() const override;
    Box3 bounds() const override;
    float band() const override { return std::numeric_limits<float>::max(); }

private:
    std::array<float, 3> c_;
    float r_;
};

/// Inside/outside of a triangle soup by its generalised winding number
/// (Jacobson et al. 2013): -1 inside (winding > 1/2), +1 outside. For
/// meshes that are not closed, where a distance field has no sign. Cost
/// O(triangles) per query: meant for filling, not for colliders.
class WindingNumberField final : public ShapeField {
public:
    explicit WindingNumberField(TriangleMesh mesh);
    std::unique_ptr<ShapeQuery> query() const override;
    Box3 bounds() const override { return bounds_; }
    float band() const override { return 0; }
    double windingNumber(const float p[3]) const;

private:
    TriangleMesh mesh_;
    Box3 bounds_;
};

struct ColliderParams {
    std::string name = "collider";
    std::shared_ptr<const ShapeField> shape;  ///< in the collider's rest (placed) frame
    RigidMotion motion;
    float restitution = 0.f;  ///< normal velocity kept (reversed) on impact, [0,1]
    float friction = 0.f;     ///< Coulomb coefficient on the tangential velocity
    /// Test the whole path of a substep (default). Off: only its end point,
    /// cheaper, but fluid can jump walls thinner than a substep's reach.
    bool sweptPath = true;
};

/// Particles on the lattice inside a shape, below a level (y up).
struct FillSource {
    std::shared_ptr<const ShapeField> shape;
    float levelY = std::numeric_limits<float>::max();  ///< fill up to this height [m]
    double volume = 0;  ///< estimated filled volume [m^3] (`sphfx check`, memory estimate)
};

struct EmitterParams {
    enum class Shape { Box, Disc, Mesh };
    Shape shape = Shape::Disc;
    uint8_t fluid = 0;                         ///< index into SimParams::fluids
    Box3 box;                                  ///< Box
    std::array<float, 3> center{0, 0, 0};      ///< Disc
    std::array<float, 3> normal{0, 1, 0};      ///< Disc (unit)
    float radius = 0.f;                        ///< Disc
    std::shared_ptr<const TriangleMesh> mesh;  ///< Mesh: points on its surface, area-weighted
    double rate = 0;                           ///< particles per second
    std::array<float, 3> velocity{0, 0, 0};    ///< initial velocity [m/s]
    float jitter = 0.f;                        ///< random velocity added, uniform in a ball [m/s]
    double lifetime = 0;                       ///< seconds; 0 = forever
    double startSeconds = 0, endSeconds = std::numeric_limits<double>::infinity();
    uint64_t seed = 1;
    /// velocity . normal [m/s]: how fast a disc's stream leaves it
    float normalSpeed() const {
        return velocity[0] * normal[0] + velocity[1] * normal[1] + velocity[2] * normal[2];
    }
    /// Particles emitted by time t (a pure function of t: emission carries
    /// no state beyond the simulated time and the id counter).
    uint64_t emittedBy(double t) const;
};

struct ForceParams {
    enum class Kind { Acceleration, Wind, Vortex };
    Kind kind = Kind::Acceleration;
    Track<3> vector;    ///< Acceleration: [m/s^2]; Wind: air velocity [m/s]
    Track<1> strength;  ///< Wind: drag rate [1/s]; Vortex: tangential acceleration [m/s^2]
    // Wind turbulence: a divergence-free sum of sine modes added to the air velocity.
    float turbulence = 0.f;          ///< amplitude [m/s]
    float turbulenceScale = 1.f;     ///< length scale [m]
    float turbulencePeriod = 1.f;    ///< time scale [s]
    // Vortex around an axis through `center`.
    std::array<float, 3> center{0, 0, 0};
    std::array<float, 3> axis{0, 1, 0};  ///< unit
    float radius = 1.f;                  ///< falloff: full strength inside, 0 beyond (linear ramp to 2 radius)
    float inward = 0.f;                  ///< radial pull towards the axis (spiral) [m/s^2]
    float lift = 0.f;                    ///< along the axis [m/s^2]
    /// Never changes anything (dropped before the run).
    bool isZero() const;
};

/// Faces of the domain box that let fluid out (removed when it crosses).
/// Bit 2a: the min face of axis a; bit 2a+1: the max face.
using OpenFaces = uint8_t;

struct SceneParams {
    std::vector<ColliderParams> colliders;
    std::vector<EmitterParams> emitters;
    std::vector<ForceParams> forces;
    OpenFaces openFaces = 0;
    /// Domain walls that hold the fluid (faces not open, axes not periodic):
    /// free slip unless the face is in `noSlipFaces` (same bit layout), where
    /// the fluid sticks to the wall, which may slide at `wallVelocity[face]`.
    uint8_t noSlipFaces = 0;
    std::array<std::array<float, 3>, 6> wallVelocity{};
    /// Bit a: axis a wraps round (both faces); needs an extent >= 2 h.
    uint8_t periodicAxes = 0;
};

/// Counts a frame's log reports.
struct SceneCounts {
    uint64_t emitted = 0;
    uint64_t removedOutside = 0;   ///< crossed an open face
    uint64_t removedExpired = 0;   ///< lifetime over
    uint64_t removedInCollider = 0;  ///< started inside a collider
    uint64_t collisions = 0;       ///< particle-substeps that hit a collider
    /// Particles an emitter did not add because fluid already filled their
    /// place (SphCore::dropNewbornsInFluid: the newborn would start above
    /// the rest density, or lift a particle next to it more than 0.1 %
    /// over its own), in all and per emitter of SceneParams::emitters
    /// (empty until one is).
    uint64_t blockedInFluid = 0;
    std::vector<uint64_t> blockedByEmitter;
    void addBlocked(std::size_t emitter, uint64_t n) {
        if (blockedByEmitter.size() <= emitter) blockedByEmitter.resize(emitter + 1, 0);
        blockedByEmitter[emitter] += n;
        blockedInFluid += n;
    }
};

struct SimParams;

/// Applies a scene to a solver's particles. Holds only configuration and
/// scratch; the particle state stays the solver's.
/// Some emitter that emits (rate > 0) has a lifetime: the particles carry
/// death times (SceneDynamics::needsDeathTimes, and `check`'s size of the
/// point clouds, whose `life_left` column follows them).
bool carriesDeathTimes(const SceneParams& scene);

class SceneDynamics {
public:
    SceneDynamics(const SimParams& params);

    bool hasColliders() const { return !colliders_.empty(); }
    bool hasFieldForces() const { return !fieldForces_.empty(); }
    /// Some emitter has a lifetime: particles carry death times.
    bool needsDeathTimes() const { return deathTimes_; }
    bool hasEmitters() const { return !emitters_.empty(); }
    uint8_t openFaces() const { return open_; }

    /// Uniform acceleration at t: gravity plus the `acceleration` forces.
    std::array<float, 3> uniformAcceleration(double t) const;
    /// Add wind and vortex accelerations (no-op without such forces).
    void addFieldAccelerations(const ParticleFrame& p, double t, float* ax, float* ay, float* az) const;

    /// Collide particle positions moved over [t0, t1] (x0 = x - dt v is the
    /// start of each path) with every collider. Per-thread queries.
    uint64_t collide(ParticleFrame& p, double t0, double t1) const;
    /// Remove particles inside a collider at time t (fill boxes that overlap one).
    uint64_t removeInsideColliders(ParticleFrame& p, double t) const;
    /// Per collider of SimParams::scene (0 for one out of reach), the
    /// particles inside it at time t, those removeInsideColliders removes
    /// (one inside two counts for both): `check` names them.
    std::vector<uint64_t> countInsideColliders(const ParticleFrame& p, double t) const;

    /// Append the particles emitters release in (t0, t1], advanced ballistically
    /// from their birth time to t1. Ids from nextId. With `from`, each new
    /// particle's emitter (its index in SimParams::scene.emitters) is
    /// appended to it.
    uint64_t emit(ParticleFrame& p, double t0, double t1, uint32_t& nextId,
                  std::vector<uint32_t>* from = nullptr) const;
    /// Remove particles past an open face or past their death time.
    void removeDead(ParticleFrame& p, double t, SceneCounts& c) const;

private:
    struct Collider {
        ColliderParams params;
        Box3 bounds;        ///< rest-frame shape bounds grown by the band
        std::size_t index;  ///< in SimParams::scene.colliders
    };
    /// 0 for each particle inside some collider at t; per collider the count.
    std::vector<uint8_t> outsideColliders(const ParticleFrame& p, double t, std::vector<uint64_t>* counts) const;
    std::vector<Collider> colliders_;
    std::size_t colliderCount_ = 0;  ///< SimParams::scene.colliders, those out of reach included
    std::vector<EmitterParams> emitters_;
    std::vector<uint32_t> emitterIndex_;  ///< per emitter: its index in SimParams::scene.emitters
    std::vector<std::vector<double>> emitterCdf_;  ///< per mesh emitter: cumulative triangle areas
    /// Per disc emitter whose velocity leaves the disc: the points of a
    /// square lattice of the particle spacing inside the disc, as (u, v)
    /// offsets along the disc's basis, row by row (empty: random points).
    std::vector<std::vector<std::array<float, 2>>> emitterLattice_;
    std::vector<ForceParams> accelForces_, fieldForces_;
    std::array<float, 3> gravity_;
    std::vector<uint8_t> emitterFluid_;
    Box3 domain_;
    uint8_t open_ = 0;
    float margin_ = 0;  ///< closest a particle is kept to a collider [m] (s / 4)
    bool multiFluid_ = false;
    bool deathTimes_ = false;
};

/// Fill every fluid's shapes (boxes, then `fills`) on the lattice; ids 0..N-1.
/// Lattice points are those of the domain-aligned lattice at the spacing.
std::size_t fillShape(const FillSource& f, const Box3& domain, float spacing, uint8_t fluid, bool multiFluid,
                      ParticleFrame& out, uint32_t& nextId);

/// The points a disc emitter whose velocity leaves the disc emits on: a
/// square lattice of the spacing inside the disc, as (u, v) offsets along
/// the disc's basis, row by row (particle k takes point k mod N). Empty for
/// any other emitter, which emits on random points.
std::vector<std::array<float, 2>> emitterLattice(const EmitterParams& e, float spacing);

/// splitmix64: the counter-based random numbers of emitters.
uint64_t splitmix64(uint64_t x);

} // namespace sphfx
