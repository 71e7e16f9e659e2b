#include "shot.h"

#include "anisotropy.h"

#include "neighbor_grid.h"

#include "content_hash.h"
#include "errors.h"
#include "frame_range.h"
#include "mesh_field.h"
#include "mesh_import.h"
#include "shot_keys.h"
#include "solver.h"
#include "surface_io.h"
#include "yaml_reader.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

namespace sphfx {

namespace fs = std::filesystem;

namespace {

constexpr double kPi = 3.14159265358979;

/// One shot file being read: one function per top-level block, all reading
/// through the table-driven YamlReader (shot_keys.cpp lists every key).
class ShotParser {
public:
    ShotParser(const YAML::Node& root, const std::string& name, const fs::path& baseDir,
               const std::map<std::string, std::string>& overridePaths)
        : r_(name, shotKeyTable(), overridePaths), root_(root), baseDir_(baseDir) {
        shot_.file = name;
    }

    Shot parse() {
        r_.checkKnownKeys(root_);
        parseFrames();
        parseDomain();
        std::copy_n(r_.vec3(root_, "", "gravity", {0.f, -9.81f, 0.f}).begin(), 3, sim().gravity);
        sim().particleSpacing = float(r_.number(root_, "", "particle_spacing", 0, 0.0, HUGE_VAL, true, true));
        parseSolver();
        checkPeriodicExtent();
        parseFluids();
        warnEmittersInsideFluid();
        parseColliders();
        parseForces();
        parseSurface();
        parsePreview();
        parseOutputs();
        r_.checkAllUsed(root_);
        for (const auto& [where, key] : emitterWhere_) shot_.emitterWhere.push_back(where + ": " + key);
        shot_.keys = r_.values();
        shot_.keysAsked.assign(r_.seen().begin(), r_.seen().end());
        return std::move(shot_);
    }

private:
    SimParams& sim() { return shot_.sim; }
    float spacing() const { return shot_.sim.particleSpacing; }

    /// A method's own keys (the table's `needs`, "solver.method=dfsph") given
    /// under another method are errors naming the key, the method it
    /// belongs to and the shot's; `needs` keys must have been read first.
    void refuseOtherMethodsKeys(const YAML::Node& map, const std::string& path) {
        const KeyTable& t = shotKeyTable();
        const std::string pat = KeyTable::patternOf(path);
        for (const auto& name : t.childrenOf(pat)) {
            const KeySpec* k = t.find(YamlReader::join(pat, name));
            if (!k || k->needs.empty()) continue;
            const auto eq = k->needs.find('=');
            const std::string key = k->needs.substr(0, eq), want = k->needs.substr(eq + 1);
            std::string now;
            for (const auto& v : r_.values())
                if (v.path == key) now = v.value;
            if (now.empty()) throw std::logic_error("shot reader: " + k->path + " checked before " + key + " was read");
            if (now != want && r_.has(map, path, name.c_str()))
                r_.fail(map[name], YamlReader::join(path, name),
                        fmt::format("applies only to {}: {} (the shot's {} is {})", key, want, key, now));
        }
    }

    /// A list item that must be a map.
    YAML::Node item(const YAML::Node& list, std::size_t k, const std::string& path) const {
        const YAML::Node n = list[k];
        if (!n.IsMap()) r_.fail(n, path, fmt::format("wrong type (got {}, expected a map)", YamlReader::show(n)));
        return n;
    }

    Box3 box(const YAML::Node& map, const std::string& path, const char* key) {
        const std::string p = YamlReader::join(path, key);
        const YAML::Node n = r_.block(map, path, key, true);
        const auto lo = r_.vec3(n, p, "min", {}, true), hi = r_.vec3(n, p, "max", {}, true);
        Box3 b;
        for (int a = 0; a < 3; ++a) {
            b.min[a] = lo[std::size_t(a)];
            b.max[a] = hi[std::size_t(a)];
            if (!(b.max[a] > b.min[a]))
                r_.fail(n["max"], p + ".max",
                        fmt::format("box is empty along {} (got min {} and max {}, expected max > min)", "xyz"[a],
                                    b.min[a], b.max[a]));
        }
        return b;
    }

    /// A constant (number or [x, y, z]) or keyframes: a list of
    /// {frame: F, value: V}, frames increasing; frames become seconds.
    template <int N>
    Track<N> track(const YAML::Node& map, const std::string& path, const char* key, bool isRequired,
                   const Track<N>& dflt = {}) {
        const std::string p = YamlReader::join(path, key);
        const YAML::Node n = r_.value(map, path, key, isRequired);
        if (!n.IsDefined()) return dflt;
        auto value = [&](const YAML::Node& v, const std::string& vp) {
            std::array<float, N> a;
            if constexpr (N == 1) a[0] = float(r_.numberNode(v, vp));
            else r_.vec3Node(v, vp, a.data());
            return a;
        };
        const bool keyed = n.IsSequence() && n.size() > 0 && n[0].IsMap();
        if (!keyed) return Track<N>::constant(value(n, p));
        Track<N> t;
        const double fps = shot_.sim.fps;
        for (std::size_t k = 0; k < n.size(); ++k) {
            const std::string kp = fmt::format("{}[{}]", p, k);
            const YAML::Node kn = item(n, k, kp);
            // a keyframe is a value's structure, not a key of the table
            for (auto it = kn.begin(); it != kn.end(); ++it)
                if (it->first.Scalar() != "frame" && it->first.Scalar() != "value")
                    r_.fail(it->first, kp + "." + it->first.Scalar(), "unknown key (expected one of: frame, value)");
            if (!kn["frame"]) r_.fail(kn, kp + ".frame", "missing required key");
            if (!kn["value"]) r_.fail(kn, kp + ".value", "missing required key");
            const double f = r_.numberNode(kn["frame"], kp + ".frame");
            const double time = (f - firstFrame_) / fps;
            if (!t.times.empty() && !(time > t.times.back()))
                r_.fail(kn["frame"], kp + ".frame",
                        fmt::format("keyframes must have increasing frames (got {} after {})", f,
                                    t.times.back() * fps + firstFrame_));
            t.times.push_back(time);
            t.values.push_back(value(kn["value"], kp + ".value"));
        }
        return t;
    }

    MeshTransform transform(const YAML::Node& map, const std::string& path) {
        MeshTransform t;
        const YAML::Node n = r_.block(map, path, "transform");
        const std::string p = path + ".transform";
        t.translate = r_.vec3(n, p, "translate", t.translate);
        t.rotateDegrees = r_.vec3(n, p, "rotate", t.rotateDegrees);
        const YAML::Node sc = r_.value(n, p, "scale");
        if (sc.IsDefined()) {
            if (sc.IsScalar()) t.scale.fill(float(r_.numberNode(sc, p + ".scale")));
            else r_.vec3Node(sc, p + ".scale", t.scale.data());
            for (float k : t.scale)
                if (k == 0.f) r_.fail(sc, p + ".scale", "a zero scale flattens the mesh (expected non-zero factors)");
        }
        return t;
    }

    /// Import the mesh named by map[key] (a path relative to the shot),
    /// placed by map.transform; the hash of its imported geometry joins the
    /// key's value.
    ImportedMesh loadMesh(const YAML::Node& map, const std::string& path, const char* key,
                          const std::string& transformAt) {
        const std::string file = r_.string(map, path, key, "", true);
        const std::string keyPath = YamlReader::join(path, key);
        const fs::path abs = fs::absolute(baseDir_ / file).lexically_normal();
        const MeshTransform placement = transform(map, transformAt);
        ImportedMesh m;
        try {
            m = importMesh(abs, placement, &shot_.sim.domain);
        } catch (const MeshError& e) {
            r_.fail(map[key], keyPath, e.what());
        }
        ShotMeshInfo info;
        info.key = keyPath;
        info.file = abs.string();
        info.fileHash = hex64(hashFile(abs));
        info.geometryHash = hex64(hashString(
            hex64(hashBytes(m.mesh.vertices.data(), m.mesh.vertices.size() * sizeof(m.mesh.vertices[0]))) + "|" +
            hex64(hashBytes(m.mesh.triangles.data(), m.mesh.triangles.size() * sizeof(m.mesh.triangles[0])))));
        info.triangles = m.report.triangles;
        info.degenerateDropped = m.report.degenerateDropped;
        info.boundaryEdges = m.report.boundaryEdges;
        info.nonManifoldEdges = m.report.nonManifoldEdges;
        info.closed = m.report.closed;
        info.reversed = m.report.reversed;
        info.volume = m.report.volume;
        info.where = r_.where(map[key], keyPath);
        info.placement = placement;
        r_.record(keyPath, fmt::format("{} (geometry xxh64 {})", file, info.geometryHash));
        const std::string where = r_.where(map[key], keyPath);
        if (m.report.degenerateDropped)
            shot_.warnings.push_back(fmt::format("{}: {}: {}: dropped {} zero-area triangle(s)", where, keyPath, file,
                                                 m.report.degenerateDropped));
        if (m.report.reversed)
            shot_.warnings.push_back(fmt::format("{}: {}: {}: the mesh was inside-out; its faces were reversed",
                                                 where, keyPath, file));
        shot_.meshes.push_back(info);
        return m;
    }

    /// The level set of the last loaded mesh, over the part of it within
    /// reach of `region` (the domain in the mesh's frame, grown by the band
    /// and two voxels):
    /// the rest of the mesh costs nothing. Null if no part is in reach and
    /// the domain is outside it; an error if the whole domain is inside it.
    std::shared_ptr<const LazyMeshLevelSet> levelSet(TriangleMesh mesh, float voxel, float band, bool closed,
                                                     const YAML::Node& keyNode, const Box3& region) {
        ShotMeshInfo& info = shot_.meshes.back();
        Box3 reach = region;
        for (int a = 0; a < 3; ++a) {
            reach.min[a] -= band + 2 * voxel;
            reach.max[a] += band + 2 * voxel;
        }
        const Box3 mb = boundsOf(mesh);
        bool inside = true, apart = false;
        for (int a = 0; a < 3; ++a) {
            inside = inside && mb.min[a] >= reach.min[a] && mb.max[a] <= reach.max[a];
            apart = apart || mb.max[a] < reach.min[a] || mb.min[a] > reach.max[a];
        }
        if (!inside && !apart) {
            TriangleMesh part;
            try {
                part = clipMeshToBox(mesh, reach, closed);
            } catch (const std::exception& e) {
                r_.fail(keyNode, info.key, fmt::format("{}: cannot cut the mesh to the domain (CGAL: {})", info.file, e.what()));
            }
            info.clipped = true;
            if (part.triangles.empty()) {
                apart = true;
                const float c[3] = {0.5f * (sim().domain.min[0] + sim().domain.max[0]),
                                    0.5f * (sim().domain.min[1] + sim().domain.max[1]),
                                    0.5f * (sim().domain.min[2] + sim().domain.max[2])};
                if (closed && WindingNumberField(mesh).windingNumber(c) > 0.5)
                    r_.fail(keyNode, info.key,
                            fmt::format("{}: the whole domain is inside the mesh (its bounds span [{}, {}] x [{}, {}] x "
                                        "[{}, {}] m): a mesh in other units? (check transform.scale)",
                                        info.file, mb.min[0], mb.max[0], mb.min[1], mb.max[1], mb.min[2], mb.max[2]));
            }
            mesh = std::move(part);
        }
        if (apart) return nullptr;
        info.trianglesInReach = mesh.triangles.size();
        info.areaInReach = surfaceArea(mesh);
        auto f = std::make_shared<const LazyMeshLevelSet>(std::move(mesh), voxel, band,
                                                          fmt::format("{}: {}: {}", info.where, info.key, info.file));
        info.field = f;
        return f;
    }

    void parseFrames() {
        const YAML::Node n = r_.value(root_, "", "frames", true);
        if (!n.IsScalar())
            r_.fail(n, "frames", fmt::format("wrong type (got {}, expected a frame range such as 1-48)", YamlReader::show(n)));
        shot_.framesText = n.Scalar();
        try {
            shot_.frames = parseFrameRange(shot_.framesText);
        } catch (const std::invalid_argument& e) {
            r_.fail(n, "frames", fmt::format("{} (got '{}', expected e.g. 1-48, 1-48x2 or 5,7,9-12)", e.what(),
                                             shot_.framesText));
        }
        firstFrame_ = shot_.frames.front();
        // A frame's time is (frame - first) / fps: the first frame decides the
        // trajectory, the rest of the range only which frames are written.
        r_.record("frames", fmt::format("first frame {}", firstFrame_));
        sim().fps = r_.number(root_, "", "fps", 24.0, 0.0, 10000.0, true);
        const std::string out = r_.string(root_, "", "output", "", true);
        if (out.empty()) r_.fail(root_["output"], "output", "empty output folder (expected a path)");
        shot_.outputDir = fs::absolute(baseDir_ / out).lexically_normal();
    }

    /// A face name (x-, x+, y-, y+, z-, z+) -> bit 0..5.
    int faceBit(const YAML::Node& n, const std::string& path) const {
        static const char* names[6] = {"x-", "x+", "y-", "y+", "z-", "z+"};
        const std::string face = n.IsScalar() ? n.Scalar() : "";
        for (int b = 0; b < 6; ++b)
            if (face == names[b]) return b;
        r_.fail(n, path, fmt::format("unknown face (got {}, expected one of x-, x+, y-, y+, z-, z+)", YamlReader::show(n)));
    }

    /// A list of faces as a bit mask.
    uint8_t faces(const YAML::Node& d, const char* key, const char* example) {
        const std::string p = std::string("domain.") + key;
        const YAML::Node n = r_.value(d, "domain", key);
        uint8_t mask = 0;
        if (!n.IsDefined()) return mask;
        if (!n.IsSequence())
            r_.fail(n, p, fmt::format("wrong type (got {}, expected a list of faces such as {})", YamlReader::show(n), example));
        for (std::size_t k = 0; k < n.size(); ++k) mask |= uint8_t(1u << faceBit(n[k], fmt::format("{}[{}]", p, k)));
        r_.record(p, faceList(mask));
        return mask;
    }

    void parseDomain() {
        SceneParams& sc = sim().scene;
        const YAML::Node d = r_.block(root_, "", "domain", true);
        const auto lo = r_.vec3(d, "domain", "min", {}, true), hi = r_.vec3(d, "domain", "max", {}, true);
        for (int a = 0; a < 3; ++a) {
            sim().domain.min[a] = lo[std::size_t(a)];
            sim().domain.max[a] = hi[std::size_t(a)];
            if (!(hi[std::size_t(a)] > lo[std::size_t(a)]))
                r_.fail(d["max"], "domain.max",
                        fmt::format("box is empty along {} (got min {} and max {}, expected max > min)", "xyz"[a],
                                    lo[std::size_t(a)], hi[std::size_t(a)]));
        }
        sc.openFaces = faces(d, "open", "[y-, x+]");
        if (const YAML::Node pn = r_.value(d, "domain", "periodic"); pn.IsDefined()) {
            if (!pn.IsSequence())
                r_.fail(pn, "domain.periodic", fmt::format("wrong type (got {}, expected a list of axes such as [x, z])", YamlReader::show(pn)));
            for (std::size_t k = 0; k < pn.size(); ++k) {
                const std::string q = fmt::format("domain.periodic[{}]", k);
                const std::string ax = pn[k].IsScalar() ? pn[k].Scalar() : "";
                const int a = ax == "x" ? 0 : ax == "y" ? 1 : ax == "z" ? 2 : -1;
                if (a < 0) r_.fail(pn[k], q, fmt::format("unknown axis (got {}, expected x, y or z)", YamlReader::show(pn[k])));
                if ((sc.openFaces >> (2 * a)) & 3)
                    r_.fail(pn[k], q, fmt::format("axis {} is periodic, so its faces cannot also be open", ax));
                sc.periodicAxes |= uint8_t(1u << a);
            }
            r_.record("domain.periodic", axisList(sc.periodicAxes));
        }
        sc.noSlipFaces = faces(d, "no_slip", "[y-]");
        for (int b = 0; b < 6; ++b)
            if ((sc.noSlipFaces >> b) & 1 && ((sc.openFaces >> b) & 1 || (sc.periodicAxes >> (b / 2)) & 1))
                r_.fail(d["no_slip"], "domain.no_slip", "an open or periodic face is not a wall");
        if (const YAML::Node wv = r_.value(d, "domain", "wall_velocity"); wv.IsDefined()) {
            if (!wv.IsMap())
                r_.fail(wv, "domain.wall_velocity", fmt::format("wrong type (got {}, expected a map such as {{y+: [0.1, 0, 0]}})", YamlReader::show(wv)));
            for (auto it = wv.begin(); it != wv.end(); ++it) {
                const std::string q = "domain.wall_velocity." + (it->first.IsScalar() ? it->first.Scalar() : "?");
                const int b = faceBit(it->first, q);
                if (!((sc.noSlipFaces >> b) & 1))
                    r_.fail(it->first, q, "only a no_slip wall drags the fluid along (list the face in domain.no_slip)");
                float v[3];
                r_.vec3Node(it->second, q, v);
                if (v[b / 2] != 0.f)
                    r_.fail(it->second, q, fmt::format("a wall slides along itself: the {} component must be 0", "xyz"[b / 2]));
                sc.wallVelocity[std::size_t(b)] = {v[0], v[1], v[2]};
            }
        }
    }

    void parseSolver() {
        const YAML::Node s = r_.block(root_, "", "solver");
        SolverParams& sp = sim().solver;
        std::vector<std::string> methods;
        for (const auto& m : solverMethods()) methods.push_back(m.name);
        sp.method = r_.choice(s, "solver", "method", sp.method, methods, "solver");
        refuseOtherMethodsKeys(s, "solver");
        sp.cfl = r_.number(s, "solver", "cfl", solverMethod(sp.method).defaultCfl, 0.0, 1.0, true);
        sp.forceFactor = r_.number(s, "solver", "force_factor", sp.forceFactor, 0.0, 1.0, true);
        sp.viscousFactor = r_.number(s, "solver", "viscous_factor", sp.viscousFactor, 0.0, 1.0, true);
        sp.maxSubsteps = r_.integer(s, "solver", "max_substeps", sp.maxSubsteps, 1, 100000000);
        sp.kernelRatio = float(r_.number(s, "solver", "kernel_ratio", sp.kernelRatio, 1.5, 4.0, false));
        sp.restitution = float(r_.number(s, "solver", "restitution", sp.restitution, 0.0, 1.0, false));
        sp.wallGhosts = r_.boolean(s, "solver", "wall_ghosts", sp.wallGhosts);
        sp.colliderBoundary = r_.boolean(s, "solver", "collider_boundary", sp.colliderBoundary);
        sp.prerollSeconds = r_.number(s, "solver", "preroll", sp.prerollSeconds, 0.0, 1e5, false);
        sp.stretchSubsteps = r_.choice(s, "solver", "max_substeps_policy", "error", {"error", "stretch"}, "policy") == "stretch";
        sp.artificialViscosity = r_.number(s, "solver", "artificial_viscosity", sp.artificialViscosity, 0.0, 1.0, false);
        sp.negativePressure = r_.choice(s, "solver", "negative_pressure", "clamp", {"clamp", "allow"}, "mode") == "allow"
                                  ? NegativePressure::Allow
                                  : NegativePressure::Clamp;
        // DFSPH (read under both methods, so both hashes see the same keys;
        // given under wcsph they were refused above)
        sp.maxDensityError = r_.number(s, "solver", "max_density_error", sp.maxDensityError, 0.0, 0.1, true);
        sp.maxDivergenceError = r_.number(s, "solver", "max_divergence_error", sp.maxDivergenceError, 0.0, 0.1, true);
        sp.maxDensityIterations = r_.integer(s, "solver", "max_density_iterations", sp.maxDensityIterations, 1, 100000);
        sp.minDensityIterations = r_.integer(s, "solver", "min_density_iterations",
                                             std::min(sp.minDensityIterations, sp.maxDensityIterations), 0,
                                             sp.maxDensityIterations);
        sp.maxDivergenceIterations =
            r_.integer(s, "solver", "max_divergence_iterations", sp.maxDivergenceIterations, 1, 100000);
        sp.minDivergenceIterations = r_.integer(s, "solver", "min_divergence_iterations",
                                                std::min(sp.minDivergenceIterations, sp.maxDivergenceIterations), 0,
                                                sp.maxDivergenceIterations);
        sp.maxDt = r_.number(s, "solver", "max_dt", sp.maxDt, 0.0, 1.0, true);
        sp.xsph = r_.number(s, "solver", "xsph", sp.xsph, 0.0, 1.0, false);
    }

    void checkPeriodicExtent() const {
        const SimParams& s = shot_.sim;
        // The neighbour grid is sparse (memory follows the particles), but
        // its cell index has 21 bits per axis.
        if (const double cells = NeighborGrid::maxCellsPerAxis(s.domain, s.kernelRadius());
            cells > NeighborGrid::kMaxCellsPerAxis)
            r_.fail(root_["domain"]["max"], "domain.max",
                    fmt::format("the domain spans {:.4g} kernel radii ({} m) along its longest axis, more than the {} "
                                "the neighbour grid can index; use a smaller domain or a larger particle_spacing",
                                cells, s.kernelRadius(), NeighborGrid::kMaxCellsPerAxis));
        for (int a = 0; a < 3; ++a)
            if ((s.scene.periodicAxes >> a) & 1 && double(s.domain.max[a]) - s.domain.min[a] < 2.0 * s.kernelRadius())
                r_.fail(root_["domain"]["periodic"], "domain.periodic",
                        fmt::format("the domain is {} m along {}, less than two kernel radii ({} m): too short to wrap",
                                    double(s.domain.max[a]) - s.domain.min[a], "xyz"[a], 2 * s.kernelRadius()));
    }

    void parseFluids() {
        const YAML::Node fluids = r_.list(root_, "", "fluids", true);
        if (fluids.size() == 0) r_.fail(fluids, "fluids", "wrong type (got a list of 0, expected a list of at least one fluid)");
        if (fluids.size() > 255) r_.fail(fluids, "fluids", fmt::format("too many fluids (got {}, expected at most 255)", fluids.size()));
        std::set<std::string> names;
        for (std::size_t i = 0; i < fluids.size(); ++i) {
            const std::string p = fmt::format("fluids[{}]", i);
            const YAML::Node f = item(fluids, i, p);
            FluidParams fp;
            fp.name = r_.string(f, p, "name", fmt::format("fluid{}", i));
            if (!names.insert(fp.name).second) r_.fail(f["name"], p + ".name", fmt::format("duplicate fluid name (got '{}')", fp.name));
            fp.restDensity = float(r_.number(f, p, "rest_density", 0, 0.0, HUGE_VAL, true, true));
            fp.viscosity = float(r_.number(f, p, "viscosity", 0, 0.0, HUGE_VAL, false, true));
            refuseOtherMethodsKeys(f, p);
            // WCSPH's equation of state; DFSPH has none (refused above)
            if (solverMethod(sim().solver.method).usesStiffness)
                fp.stiffness = float(r_.number(f, p, "stiffness", 0, 0.0, HUGE_VAL, true, true));
            sphereTop_ = -HUGE_VAL;
            parseSources(f, p, fp);
            parseEmitters(f, p, uint8_t(i));
            if (solverMethod(sim().solver.method).usesStiffness) warnSoftStiffness(f, p, fp, uint8_t(i));
            sim().fluids.push_back(std::move(fp));
        }
    }

    void parseSources(const YAML::Node& f, const std::string& p, FluidParams& fp) {
        const YAML::Node src = r_.list(f, p, "sources");
        if (!src.IsDefined()) return;
        for (std::size_t k = 0; k < src.size(); ++k) {
            const std::string sp = fmt::format("{}.sources[{}]", p, k);
            const YAML::Node sn = item(src, k, sp);
            const int shapes = int(r_.has(sn, sp, "box")) + int(r_.has(sn, sp, "sphere")) + int(r_.has(sn, sp, "mesh"));
            if (shapes != 1) r_.fail(sn, sp, "expected exactly one source shape (box, sphere or mesh)");
            if (r_.has(sn, sp, "sphere")) {
                const std::string q = sp + ".sphere";
                const YAML::Node sph = r_.block(sn, sp, "sphere");
                const auto c = r_.vec3(sph, q, "center", {}, true);
                const float rad = float(r_.number(sph, q, "radius", 0, 0.0, HUGE_VAL, true, true));
                FillSource fs{std::make_shared<SphereField>(c, rad)};
                fs.volume = 4.0 / 3.0 * kPi * rad * rad * rad;
                sphereTop_ = std::max(sphereTop_, up(c.data()) + rad);
                fp.fills.push_back(fs);
            } else if (r_.has(sn, sp, "mesh")) {
                fp.fills.push_back(meshFill(r_.block(sn, sp, "mesh"), sp + ".mesh"));
            } else {
                const Box3 b = box(sn, sp, "box");
                refuseOutsideDomain(b, sn["box"], sp + ".box", "box", "");
                fp.boxSources.push_back(b);
            }
        }
    }

    FillSource meshFill(const YAML::Node& mn, const std::string& q) {
        const bool winding = r_.boolean(mn, q, "winding_number", false);
        ImportedMesh m = loadMesh(mn, q, "file", q);
        if (!m.report.closed && !winding)
            r_.fail(mn["file"], q + ".file",
                    fmt::format("{}: the mesh is not closed ({} boundary edge(s), {} non-manifold edge(s)), so "
                                "it has no inside to fill; close it, or set winding_number: true to fill "
                                "where its generalised winding number exceeds 1/2",
                                mn["file"].Scalar(), m.report.boundaryEdges, m.report.nonManifoldEdges));
        const bool hasLevel = r_.has(mn, q, "level"), hasHeight = r_.has(mn, q, "height");
        if (hasLevel && hasHeight) r_.fail(mn, q, "give either level (a fraction of the mesh's height) or height (metres), not both");
        const Box3 mb = boundsOf(m.mesh);
        const float lo = mb.min[1], hi = mb.max[1];
        FillSource fs;
        fs.levelY = hasHeight ? float(r_.number(mn, q, "height", 0, -HUGE_VAL, HUGE_VAL, false))
                              : float(lo + r_.number(mn, q, "level", 1.0, 0.0, 1.0, false) * (hi - lo));
        double bboxVolume = 1;
        for (int a = 0; a < 3; ++a) bboxVolume *= double(mb.max[a]) - mb.min[a];
        // an open mesh's volume is not defined: its box bounds it
        fs.volume = (m.report.closed ? m.report.volume : bboxVolume) *
                    std::clamp(double(fs.levelY - lo) / double(hi - lo), 0.0, 1.0);
        if (winding) {
            fs.shape = std::make_shared<WindingNumberField>(std::move(m.mesh));
        } else {
            fs.shape = levelSet(std::move(m.mesh), 0.5f * spacing(), 2.f * spacing(), true, mn["file"], sim().domain);
            if (!fs.shape)
                r_.fail(mn["file"], q + ".file", fmt::format("{}: no part of the mesh is inside the domain: it fills nothing", mn["file"].Scalar()));
        }
        return fs;
    }

    void parseEmitters(const YAML::Node& f, const std::string& p, uint8_t fluid) {
        const YAML::Node ems = r_.list(f, p, "emitters");
        if (!ems.IsDefined()) return;
        for (std::size_t k = 0; k < ems.size(); ++k) {
            const std::string q = fmt::format("{}.emitters[{}]", p, k);
            const YAML::Node en = item(ems, k, q);
            EmitterParams e;
            e.fluid = fluid;
            const std::string shape = r_.choice(en, q, "shape", "", {"disc", "box", "mesh"}, "emitter shape", true);
            r_.setContext(q, fmt::format("shape '{}'", shape));
            if (shape == "disc") {
                e.shape = EmitterParams::Shape::Disc;
                e.center = r_.vec3(en, q, "center", {}, true);
                e.normal = r_.direction(en, q, "normal", e.normal, "the disc's normal direction");
                e.radius = float(r_.number(en, q, "radius", 0, 0.0, HUGE_VAL, true, true));
            } else if (shape == "box") {
                e.shape = EmitterParams::Shape::Box;
                e.box = box(en, q, "box");
            } else {
                e.shape = EmitterParams::Shape::Mesh;
                e.mesh = std::make_shared<TriangleMesh>(std::move(loadMesh(en, q, "mesh", q).mesh));
            }
            e.rate = r_.number(en, q, "rate", 0, 0.0, 1e12, false, true);
            e.velocity = r_.vec3(en, q, "velocity", e.velocity);
            e.jitter = float(r_.number(en, q, "jitter", 0, 0.0, HUGE_VAL, false));
            e.lifetime = r_.number(en, q, "lifetime", 0, 0.0, HUGE_VAL, false);
            const double sf = r_.number(en, q, "start_frame", firstFrame_, -HUGE_VAL, HUGE_VAL, false);
            e.startSeconds = (sf - firstFrame_) / sim().fps;
            if (r_.has(en, q, "end_frame")) {
                const double ef = r_.number(en, q, "end_frame", 0, -HUGE_VAL, HUGE_VAL, false);
                if (!(ef > sf)) r_.fail(en["end_frame"], q + ".end_frame", fmt::format("not after start_frame (got {}, start_frame {})", ef, sf));
                e.endSeconds = (ef - firstFrame_) / sim().fps;
                if (ef <= firstFrame_)
                    shot_.warnings.push_back(fmt::format(
                        "{}: {}.end_frame: {} is not after the first frame ({} of frames {}): the emitter adds no "
                        "particle to any frame",
                        r_.where(en["end_frame"], q + ".end_frame"), q, ef, firstFrame_, shot_.framesText));
            }
            if (const int last = shot_.frames.back(); sf >= last)
                shot_.warnings.push_back(fmt::format(
                    "{}: {}.start_frame: {} is not before the last frame ({} of frames {}): the emitter adds no "
                    "particle to any frame written (extend frames to see it)",
                    r_.where(en["start_frame"], q + ".start_frame"), q, sf, last, shot_.framesText));
            e.seed = uint64_t(r_.integer(en, q, "seed", 1, 0, std::numeric_limits<int>::max()));
            if (e.shape == EmitterParams::Shape::Disc && e.rate > 0) warnDiscPacking(e, en, q);
            refuseEmitterOutsideDomain(e, en, q);
            sim().scene.emitters.push_back(e);
            emitterWhere_.push_back({r_.where(en, q), q});
        }
    }

    /// Height of a point along -gravity [m] (0 without gravity).
    double up(const float x[3]) const {
        const float* g = shot_.sim.gravity;
        const double gn = std::sqrt(double(g[0]) * g[0] + double(g[1]) * g[1] + double(g[2]) * g[2]);
        return gn > 0 ? -(double(x[0]) * g[0] + double(x[1]) * g[1] + double(x[2]) * g[2]) / gn : 0.0;
    }
    double highestCorner(const Box3& b, bool lowest = false) const {
        double r = lowest ? HUGE_VAL : -HUGE_VAL;
        for (int c = 0; c < 8; ++c) {
            const float x[3] = {c & 1 ? b.max[0] : b.min[0], c & 2 ? b.max[1] : b.min[1], c & 4 ? b.max[2] : b.min[2]};
            r = lowest ? std::min(r, up(x)) : std::max(r, up(x));
        }
        return r;
    }

    /// WCSPH compresses by about (v / c)^2 where v is the flow's speed and
    /// c = sqrt(stiffness) the sound speed; the usual rule is c >= 10 v
    /// (about 1 %). A fluid whose sound speed is under 5x what it reaches
    /// falling from its highest source or emitter to the domain's floor
    /// (plus an emitter's own speed) is warned about: the soft, bouncy water
    /// a lowered stiffness gives (a stiffness of 1 compressed a splash by
    /// 234 %). Mesh fills are not counted.
    void warnSoftStiffness(const YAML::Node& f, const std::string& p, const FluidParams& fp, uint8_t fluid) {
        const float* g = sim().gravity;
        const double gn = std::sqrt(double(g[0]) * g[0] + double(g[1]) * g[1] + double(g[2]) * g[2]);
        if (!(gn > 0)) return;
        const double floor = highestCorner(sim().domain, true);
        double top = sphereTop_, v2 = 0;
        for (const Box3& b : fp.boxSources) top = std::max(top, highestCorner(b));
        for (const EmitterParams& e : sim().scene.emitters) {
            if (e.fluid != fluid) continue;
            double t = -HUGE_VAL;
            if (e.shape == EmitterParams::Shape::Disc) t = up(e.center.data()) + e.radius;
            else if (e.shape == EmitterParams::Shape::Box) t = highestCorner(e.box);
            else if (e.mesh)
                for (const auto& x : e.mesh->vertices) t = std::max(t, up(x.data()));
            const double ve2 = double(e.velocity[0]) * e.velocity[0] + double(e.velocity[1]) * e.velocity[1] +
                               double(e.velocity[2]) * e.velocity[2];
            v2 = std::max(v2, ve2 + 2 * gn * std::max(0.0, t - floor));
        }
        if (top > -HUGE_VAL) v2 = std::max(v2, 2 * gn * std::max(0.0, top - floor));
        const double v = std::sqrt(v2), c = std::sqrt(double(fp.stiffness));
        if (!(v > 0) || c >= 5 * v) return;
        shot_.warnings.push_back(fmt::format(
            "{}: {}.stiffness: sound speed sqrt({}) = {:.3g} m/s is under 5x the {:.3g} m/s fluid '{}' reaches "
            "falling to the floor: WCSPH will compress it by about (v/c)^2 = {:.2g} % and make it bouncy; "
            "stiffness >= {:.3g} (c = 10 v) keeps it near 1 %, or use solver.method: dfsph",
            r_.where(f["stiffness"], p + ".stiffness"), p, fp.stiffness, c, v, fp.name, 100 * v2 / (c * c),
            100 * v2));
    }

    /// An emitter whose centre (a disc's, a box's) starts inside a fluid's box
    /// source would emit onto lattice sites that fluid already fills: the
    /// solver does not add those particles (SphCore::dropNewbornsInFluid;
    /// until 0.3.8 they were added at twice the density and flung apart: a
    /// 1 m/s jet in a pool reached 11 m/s under WCSPH and 38 m/s under
    /// DFSPH), so the emitter emits little or nothing. A warning, not an
    /// error: the pool may be meant to drain first. Fill meshes are not tested.
    void warnEmittersInsideFluid() {
        const auto& ems = sim().scene.emitters;
        for (std::size_t k = 0; k < ems.size(); ++k) {
            const EmitterParams& e = ems[k];
            if (e.shape == EmitterParams::Shape::Mesh || e.rate <= 0) continue;
            float c[3];
            for (int a = 0; a < 3; ++a)
                c[a] = e.shape == EmitterParams::Shape::Disc ? e.center[a] : 0.5f * (e.box.min[a] + e.box.max[a]);
            for (const FluidParams& f : sim().fluids)
                for (std::size_t b = 0; b < f.boxSources.size(); ++b) {
                    const Box3& x = f.boxSources[b];
                    bool inside = true;
                    for (int a = 0; a < 3; ++a) inside = inside && c[a] > x.min[a] && c[a] < x.max[a];
                    if (!inside) continue;
                    shot_.warnings.push_back(fmt::format(
                        "{}: {}: the emitter's centre [{}, {}, {}] is inside box source {} of fluid '{}' ([{}, {}, {}] to "
                        "[{}, {}, {}]): where fluid already fills its place no particle is emitted (it would start at up "
                        "to twice the density and be flung apart), so this emitter emits little or nothing until "
                        "the fluid there moves away; emit from above the surface or outside the fluid",
                        emitterWhere_[k].first, emitterWhere_[k].second, c[0], c[1], c[2], b + 1, f.name, x.min[0],
                        x.min[1], x.min[2], x.max[0], x.max[1], x.max[2]));
                }
        }
    }

    /// An emitter's particles are born on its disc, in its box or on its
    /// mesh: all of it inside the domain (a box emitter 10 m outside a closed
    /// domain made the state non-finite in the second frame, and the error
    /// advised a smaller cfl).
    void refuseEmitterOutsideDomain(const EmitterParams& e, const YAML::Node& en, const std::string& q) {
        Box3 b{};
        std::string what = "box";
        if (e.shape == EmitterParams::Shape::Box) {
            b = e.box;
        } else if (e.shape == EmitterParams::Shape::Disc) {
            what = "disc";
            for (int a = 0; a < 3; ++a) {  // the disc's extent along each axis: r sqrt(1 - n_a^2)
                const float ext = e.radius * std::sqrt(std::max(0.f, 1.f - e.normal[a] * e.normal[a]));
                b.min[a] = e.center[a] - ext, b.max[a] = e.center[a] + ext;
            }
        } else {
            what = "mesh";
            b = boundsOf(*e.mesh);
        }
        const char* key = e.shape == EmitterParams::Shape::Box ? "box" : e.shape == EmitterParams::Shape::Disc ? "center" : "mesh";
        refuseOutsideDomain(b, en[key].IsDefined() ? en[key] : en, q + "." + key, "the emitter's " + what,
                            ": its particles would be born outside");
    }

    /// `b` within the domain, else an error at `n`: "<what> reaches outside
    /// the domain along x (got [..], expected within [..])<why>".
    void refuseOutsideDomain(const Box3& b, const YAML::Node& n, const std::string& path, const std::string& what,
                             const char* why) {
        const Box3& dom = sim().domain;
        for (int a = 0; a < 3; ++a)
            if (b.min[a] < dom.min[a] || b.max[a] > dom.max[a])
                r_.fail(n, path,
                        fmt::format("{} reaches outside the domain along {} (got [{}, {}], expected within [{}, {}]){}",
                                    what, "xyz"[a], b.min[a], b.max[a], dom.min[a], dom.max[a], why));
    }

    /// A disc whose velocity leaves it emits on its lattice (sim/scene.h):
    /// N points, each point's particles |v.n| N / rate apart along the
    /// stream, so it holds N |v.n| / s particles per second at the spacing.
    /// Measured (a 3 cm disc at 1.5 m/s and 1 cm, 29 points, both solvers,
    /// fastest particle at 0.125 s against free fall's 2.73 m/s): 0.98
    /// spacings apart 2.68 / 2.72 m/s, 0.95 2.68 / 3.51, 0.92 6.9 / 3.9,
    /// 0.87 5.7 / 4.0, 0.67 22 / 6.7 (DFSPH / WCSPH). Until 0.3.5 the warning
    /// came at 1.5x the disc's area x speed / s^3 (the 0.67 case passed).
    /// A disc without normal speed (random points) keeps that measure.
    void warnDiscPacking(const EmitterParams& e, const YAML::Node& en, const std::string& q) {
        const double vn = std::fabs(double(e.normalSpeed()));
        const double s = spacing();
        const std::size_t points = emitterLattice(e, float(s)).size();
        if (points > 0) {
            const double holds = double(points) * vn / s;
            const double apart = holds / e.rate;  // spacings between one point's particles
            if (apart < 0.97)
                shot_.warnings.push_back(fmt::format(
                    "{}: {}.rate: {} particles/s from a disc whose {} lattice points hold {:.0f}/s at this speed: "
                    "each point's particles start {:.2f} spacings apart along the stream and are pushed apart "
                    "violently (the stream sprays; those that would start denser than the fluid are not emitted at "
                    "all); at most {:.0f}/s at this speed, or raise the velocity along the normal",
                    r_.where(en["rate"], q + ".rate"), q, e.rate, points, holds, apart, holds));
            return;
        }
        const double holds = kPi * double(e.radius) * e.radius * vn / (s * s * s);
        if (e.rate > 1.5 * holds)
            shot_.warnings.push_back(fmt::format(
                "{}: {}.rate: {} particles/s into a disc stream that holds {:.0f}/s at the particle spacing "
                "(area x normal speed / spacing^3): the particles start {:.1f}x too densely packed and are "
                "pushed apart violently, or not emitted where they would start denser than the fluid; lower the "
                "rate or raise the velocity along the normal",
                r_.where(en["rate"], q + ".rate"), q, e.rate, holds, holds > 0 ? e.rate / holds : HUGE_VAL));
    }

    void parseColliders() {
        const YAML::Node cs = r_.list(root_, "", "colliders");
        if (!cs.IsDefined()) return;
        for (std::size_t k = 0; k < cs.size(); ++k) {
            const std::string q = fmt::format("colliders[{}]", k);
            const YAML::Node cn = item(cs, k, q);
            ColliderParams c;
            c.name = r_.string(cn, q, "name", fmt::format("collider{}", k));
            ImportedMesh m = loadMesh(cn, q, "mesh", q);
            if (!m.report.closed)
                shot_.warnings.push_back(fmt::format(
                    "{}: {}.mesh: the collider mesh is not closed ({} boundary edge(s), {} non-manifold edge(s)); its "
                    "inside may be wrong, but fluid is still kept on the side it comes from",
                    r_.where(cn["mesh"], q + ".mesh"), q, m.report.boundaryEdges, m.report.nonManifoldEdges));
            c.restitution = float(r_.number(cn, q, "restitution", 0, 0.0, 1.0, false));
            c.friction = float(r_.number(cn, q, "friction", 0, 0.0, HUGE_VAL, false));
            c.sweptPath = r_.boolean(cn, q, "swept", true);
            const float voxel = float(r_.number(cn, q, "voxel_size", 0.5 * spacing(), 0.0, HUGE_VAL, true));
            if (voxel > spacing())
                r_.fail(cn["voxel_size"], q + ".voxel_size", fmt::format("coarser than the particle spacing (got {} m, expected <= {} m): thin parts would vanish", voxel, spacing()));
            const YAML::Node mo = r_.block(cn, q, "motion");
            const std::string mq = q + ".motion";
            if (mo.IsDefined()) {
                c.motion.pivot = r_.vec3(mo, mq, "pivot", c.motion.pivot);
                c.motion.translate = track<3>(mo, mq, "translate", false, c.motion.translate);
                c.motion.rotateDegrees = track<3>(mo, mq, "rotate", false, c.motion.rotateDegrees);
            }
            // exact distances over a substep's reach: margin (s/4, room for s/2) + h + a voxel
            c.shape = levelSet(std::move(m.mesh), voxel, 0.5f * spacing() + sim().kernelRadius() + voxel,
                               m.report.closed, cn["mesh"], domainInRestFrame(c.motion));
            if (!c.shape) {
                shot_.warnings.push_back(fmt::format(
                    "{}: {}.mesh: no part of the collider is within reach of the domain: it is ignored (no level set)",
                    r_.where(cn["mesh"], q + ".mesh"), q));
                continue;
            }
            shot_.meshes.back().collider = int(sim().scene.colliders.size());
            sim().scene.colliders.push_back(c);
        }
    }

    /// A moving collider is queried in its rest frame, where the domain
    /// moves: the box that holds the domain there at every pose. Poses are
    /// sampled at the keys and at most 1 degree of Euler angle apart between
    /// them (translation is linear between keys, so its extremes are at the
    /// keys); the chord a corner cuts between samples, < 1e-3 of its distance
    /// from the pivot, is added. Held before the first and after the last key.
    Box3 domainInRestFrame(const RigidMotion& m) const {
        const Box3& d = shot_.sim.domain;
        if (m.translate.alwaysZero() && m.rotateDegrees.alwaysZero()) return d;
        std::vector<double> keys(m.translate.times);
        keys.insert(keys.end(), m.rotateDegrees.times.begin(), m.rotateDegrees.times.end());
        std::sort(keys.begin(), keys.end());
        keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
        std::vector<double> times;
        for (std::size_t i = 0; i < keys.size(); ++i) {
            times.push_back(keys[i]);
            if (i + 1 == keys.size() || m.rotateDegrees.empty()) continue;
            const auto a = m.rotateDegrees.at(keys[i]), b = m.rotateDegrees.at(keys[i + 1]);
            double turn = 0;
            for (int k = 0; k < 3; ++k) turn = std::max(turn, std::fabs(double(b[k]) - a[k]));
            const int steps = int(std::ceil(turn));
            for (int j = 1; j < steps; ++j) times.push_back(keys[i] + (keys[i + 1] - keys[i]) * j / steps);
        }
        Box3 r;
        for (int a = 0; a < 3; ++a) r.min[a] = HUGE_VALF, r.max[a] = -HUGE_VALF;
        double farthest = 0;
        for (double t : times) {
            const Pose pose = m.at(t);
            for (int corner = 0; corner < 8; ++corner) {
                const float w[3] = {corner & 1 ? d.max[0] : d.min[0], corner & 2 ? d.max[1] : d.min[1],
                                    corner & 4 ? d.max[2] : d.min[2]};
                float l[3];
                pose.toLocal(w, l);
                double r2 = 0;
                for (int a = 0; a < 3; ++a) {
                    r.min[a] = std::min(r.min[a], l[a]);
                    r.max[a] = std::max(r.max[a], l[a]);
                    r2 += (double(l[a]) - m.pivot[std::size_t(a)]) * (double(l[a]) - m.pivot[std::size_t(a)]);
                }
                farthest = std::max(farthest, std::sqrt(r2));
            }
        }
        for (int a = 0; a < 3; ++a) r.min[a] -= float(1e-3 * farthest), r.max[a] += float(1e-3 * farthest);
        return r;
    }

    void parseForces() {
        const YAML::Node fs = r_.list(root_, "", "forces");
        if (!fs.IsDefined()) return;
        for (std::size_t k = 0; k < fs.size(); ++k) {
            const std::string q = fmt::format("forces[{}]", k);
            const YAML::Node fn = item(fs, k, q);
            const std::string type = r_.choice(fn, q, "type", "", {"acceleration", "wind", "vortex"}, "force", true);
            r_.setContext(q, fmt::format("type '{}'", type));
            ForceParams f;
            if (type == "acceleration") {
                f.kind = ForceParams::Kind::Acceleration;
                f.vector = track<3>(fn, q, "value", true);
            } else if (type == "wind") {
                f.kind = ForceParams::Kind::Wind;
                f.vector = track<3>(fn, q, "velocity", true);
                f.strength = track<1>(fn, q, "drag", true);
                if (const YAML::Node t = r_.block(fn, q, "turbulence"); t.IsDefined()) {
                    const std::string tq = q + ".turbulence";
                    f.turbulence = float(r_.number(t, tq, "amplitude", 0, 0.0, HUGE_VAL, false, true));
                    f.turbulenceScale = float(r_.number(t, tq, "scale", 0, 0.0, HUGE_VAL, true, true));
                    f.turbulencePeriod = float(r_.number(t, tq, "period", 1.0, 0.0, HUGE_VAL, true));
                }
            } else {
                f.kind = ForceParams::Kind::Vortex;
                f.center = r_.vec3(fn, q, "center", {}, true);
                f.axis = r_.direction(fn, q, "axis", f.axis, "the vortex axis direction");
                f.strength = track<1>(fn, q, "strength", true);
                f.radius = float(r_.number(fn, q, "radius", 0, 0.0, HUGE_VAL, true, true));
                f.inward = float(r_.number(fn, q, "inward", 0, -HUGE_VAL, HUGE_VAL, false));
                f.lift = float(r_.number(fn, q, "lift", 0, -HUGE_VAL, HUGE_VAL, false));
            }
            sim().scene.forces.push_back(f);
        }
    }

    void parseSurface() {
        const float s = spacing();
        ShotSurface& sf = shot_.surface;
        const YAML::Node n = r_.block(root_, "", "surface");
        sf.voxelSize = float(r_.number(n, "surface", "voxel_size", 0.5 * s, 0.0, HUGE_VAL, true));
        sf.kernelRadius = float(r_.number(n, "surface", "kernel_radius", 2.0 * s, 0.0, HUGE_VAL, true));
        // The float's shortest decimal form, so a range in a message reads 0.04, not 0.0399999991
        const double R = std::stod(fmt::format("{}", sf.kernelRadius));
        sf.iso = float(r_.number(n, "surface", "iso", 0.0, 0.0, 1.0, true));
        if (r_.has(n, "surface", "iso") && sf.iso >= 1.f)
            r_.fail(n["iso"], "surface.iso", fmt::format("out of range (got {}, expected in (0, 1))", sf.iso));
        sf.smoothing = r_.integer(n, "surface", "smoothing", 0, 0, 100);
        sf.preserveVolume = r_.boolean(n, "surface", "preserve_volume", true);
        sf.minComponentVolume = r_.number(n, "surface", "min_component_volume", 0.0, 0.0, HUGE_VAL, false);
        sf.offset = float(r_.number(n, "surface", "offset", 0.0, -4.0 * R, 4.0 * R, false));
        sf.velocity = r_.boolean(n, "surface", "velocity", false);
        sf.separateFluids = r_.boolean(n, "surface", "separate_fluids", true);
        if (sf.separateFluids && sim().fluids.size() > 1)  // the names go into file names
            for (std::size_t i = 0; i < sim().fluids.size(); ++i) {
                const std::string& name = sim().fluids[i].name;
                const bool plain = !name.empty() && std::all_of(name.begin(), name.end(), [](unsigned char c) {
                    return std::isalnum(c) || c == '_' || c == '-';
                });
                if (!plain) {
                    const YAML::Node fn = root_["fluids"][i]["name"];
                    r_.fail(fn.IsDefined() ? fn : root_["fluids"][i], fmt::format("fluids[{}].name", i),
                            fmt::format("'{}' goes into the surface files' names (surface.separate_fluids): "
                                        "letters, digits, _ and - only",
                                        name));
                }
            }
        sf.anisotropic = r_.choice(n, "surface", "method", "metaball", {"metaball", "anisotropic"}, "surfacing method") ==
                         "anisotropic";
        refuseOtherMethodsKeys(n, "surface");  // the anisotropic kernels' keys under the metaball
        sf.anisotropySmoothing = float(r_.number(n, "surface", "anisotropy_smoothing", 0.0, 0.0, 1.0, false));
        sf.anisotropyMaxStretch = float(r_.number(n, "surface", "anisotropy_max_stretch", 4.0, 1.0, 16.0, false));
        sf.anisotropyMinNeighbours = r_.integer(n, "surface", "anisotropy_min_neighbours", 6, 0, 10000);
        if (sf.anisotropic && sf.iso <= 0.f) {
            // The default iso is phi on a lattice block's face; strong
            // smoothing pulls the face's kernels in so far that none is left.
            AnisotropyParams ap;
            ap.kernelRadius = sf.kernelRadius;
            ap.particleSpacing = s;
            ap.smoothing = sf.anisotropySmoothing;
            ap.maxStretch = sf.anisotropyMaxStretch;
            ap.minNeighbours = sf.anisotropyMinNeighbours;
            const double iso = anisotropicFaceIsoValue(ap);
            if (!(iso >= 1e-3 && iso < 1))
                r_.fail(r_.has(n, "surface", "anisotropy_smoothing") ? n["anisotropy_smoothing"] : n,
                        "surface.anisotropy_smoothing",
                        fmt::format("{} with anisotropy_max_stretch {} leaves a flat face with no field to put the "
                                    "surface on (face-calibrated iso {:.2g}); lower the smoothing (at kernel_radius 2 s "
                                    "and max_stretch 4, 0.1 or less keeps the iso above 0.04) or give surface.iso",
                                    sf.anisotropySmoothing, sf.anisotropyMaxStretch, iso));
        }
        if (sf.kernelRadius > 8 * 8 * sf.voxelSize)
            r_.fail(n, "surface.kernel_radius", fmt::format("more than 64 voxels (got {} m with voxel_size {} m)",
                                                            sf.kernelRadius, sf.voxelSize));
        if (sf.kernelRadius < sf.voxelSize)
            r_.fail(n, "surface.kernel_radius", fmt::format("smaller than one voxel (got {} m, voxel_size {} m, expected >= voxel_size)",
                                                            sf.kernelRadius, sf.voxelSize));
    }

    void parsePreview() {
        ShotPreview& pv = shot_.preview;
        const YAML::Node n = r_.block(root_, "", "preview");
        const YAML::Node res = r_.value(n, "preview", "resolution");
        if (res.IsDefined()) {
            if (!res.IsSequence() || res.size() != 2)
                r_.fail(res, "preview.resolution",
                        fmt::format("wrong type (got {}, expected [width, height])", YamlReader::show(res)));
            for (std::size_t k = 0; k < 2; ++k) {
                const double v = r_.numberNode(res[k], "preview.resolution");
                if (!(v >= 64 && v <= 8192 && v == std::floor(v) && std::fmod(v, 2.0) == 0))
                    r_.fail(res[k], "preview.resolution",
                            fmt::format("out of range (got {}, expected an even number of pixels from 64 to 8192: "
                                        "movies need even sizes)", v));
                (k == 0 ? pv.width : pv.height) = int(v);
            }
        }
        const std::string src = r_.choice(n, "preview", "source", "auto", {"auto", "surface", "particles"}, "source");
        pv.source = src == "surface" ? ShotPreview::Source::Surface
                    : src == "particles" ? ShotPreview::Source::Particles : ShotPreview::Source::Auto;
        // the free fall over the height the preview frames: the domain's, or
        // the shot's stage in a much larger domain (previewStage)
        const Box3 d = previewStage(shot_);
        const float g = std::sqrt(sim().gravity[0] * sim().gravity[0] + sim().gravity[1] * sim().gravity[1] +
                                  sim().gravity[2] * sim().gravity[2]);
        float height = 0;  // the stage's extent along gravity
        for (int a = 0; a < 3; ++a)
            if (g > 0) height += std::fabs(sim().gravity[a] / g) * (d.max[a] - d.min[a]);
        const double freeFall = g > 0 ? std::sqrt(2.0 * g * height) : 1.0;  // no gravity: 1 m/s
        pv.speedMax = float(r_.number(n, "preview", "speed_max", freeFall, 0.0, HUGE_VAL, true));
        const YAML::Node cam = r_.block(n, "preview", "camera");
        pv.hasPosition = r_.has(cam, "preview.camera", "position");
        pv.hasTarget = r_.has(cam, "preview.camera", "target");
        pv.position = r_.vec3(cam, "preview.camera", "position", pv.position);
        pv.target = r_.vec3(cam, "preview.camera", "target", pv.target);
        pv.fovDegrees = float(r_.number(cam, "preview.camera", "fov", 40.0, 1.0, 170.0, true));
        if (pv.fovDegrees >= 170.f)
            r_.fail(cam["fov"], "preview.camera.fov", fmt::format("out of range (got {}, expected in (1, 170))", pv.fovDegrees));
        if (pv.hasPosition && pv.hasTarget && pv.position == pv.target)
            r_.fail(cam["target"], "preview.camera.target", "the camera looks at its own position (expected a point apart from it)");
    }

    void parseOutputs() {
        const YAML::Node o = r_.block(root_, "", "outputs");
        ShotOutputs& out = shot_.outputs;
        out.particles = r_.string(o, "outputs", "particles", out.particles);
        out.log = r_.string(o, "outputs", "log", out.log);
        out.mesh = r_.string(o, "outputs", "mesh", out.mesh);
        out.volume = r_.string(o, "outputs", "volume", out.volume);
        out.surfaceLog = r_.string(o, "outputs", "surface_log", out.surfaceLog);
        out.preview = r_.string(o, "outputs", "preview", out.preview);
        out.previewLog = r_.string(o, "outputs", "preview_log", out.previewLog);
        out.points = r_.string(o, "outputs", "points", out.points);
        for (const char* key : {"particles", "mesh", "volume", "preview"}) {
            const std::string k = key;
            const std::string& pat =
                k == "particles" ? out.particles : k == "mesh" ? out.mesh : k == "volume" ? out.volume : out.preview;
            if (!hasFrameToken(pat))
                r_.fail(o[key] ? o[key] : o, std::string("outputs.") + key,
                        fmt::format("pattern has no frame token, every frame would overwrite one file (got '{}', expected "
                                    "e.g. name.$F4.ext or name.####.ext)", pat));
        }
        if (o["points"] && !hasFrameToken(out.points))
            r_.fail(o["points"], "outputs.points",
                    fmt::format("pattern has no frame token, every frame would overwrite one file (got '{}', expected "
                                "e.g. points/points.$F4.ply)", out.points));
        if (o["points"] && fs::path(out.points).extension() != ".ply")
            r_.fail(o["points"], "outputs.points",
                    fmt::format("point clouds are PLY files (got '{}', expected a name ending in .ply)", out.points));
        if (fs::path(out.preview).extension() != ".png")
            r_.fail(o["preview"] ? o["preview"] : o, "outputs.preview",
                    fmt::format("previews are PNG images (got '{}', expected a name ending in .png)", out.preview));
        const std::string ext = fs::path(out.mesh).extension().string();
        if (!isMeshExtension(ext))
            r_.fail(o["mesh"] ? o["mesh"] : o, "outputs.mesh",
                    fmt::format("unknown mesh format (got '{}', expected a name ending in .obj or .ply)", out.mesh));
        if (shot_.surface.velocity && ext == ".obj")
            shot_.warnings.push_back(fmt::format(
                "{}: surface.velocity: an OBJ mesh cannot carry vertex velocity (the VDB's `vel` grid has it); "
                "outputs.mesh: surface/surface.$F4.ply writes it on every vertex",
                r_.where(root_["surface"]["velocity"], "surface.velocity")));
    }

    YamlReader r_;
    std::vector<std::pair<std::string, std::string>> emitterWhere_;  // per emitter: file:line:col and key
    double sphereTop_ = -HUGE_VAL;  // the fluid being read: its sphere sources' highest point along -gravity
    const YAML::Node& root_;
    fs::path baseDir_;
    Shot shot_;
    int firstFrame_ = 1;
};

/// Removes the file's keys matching `pattern` ("fluids[].stiffness") below
/// `node` that no --set gave; appends their concrete paths and lines.
void dropKeys(YAML::Node node, const std::vector<std::string>& parts, std::size_t i, const std::string& at,
              const std::map<std::string, std::string>& overridden, std::vector<std::string>& dropped) {
    if (!node.IsMap()) return;
    std::string key = parts[i];
    const bool list = key.size() > 2 && key.compare(key.size() - 2, 2, "[]") == 0;
    if (list) key.resize(key.size() - 2);
    const YAML::Node child = static_cast<const YAML::Node&>(node)[key];  // const: no node created
    if (!child.IsDefined() || child.IsNull()) return;
    const std::string path = YamlReader::join(at, key);
    if (i + 1 == parts.size()) {
        if (overridden.count(path)) return;  // given on the command line: the reader decides
        dropped.push_back(fmt::format("{} (line {})", path, child.Mark().line + 1));
        node.remove(key);
    } else if (list && child.IsSequence()) {
        for (std::size_t k = 0; k < child.size(); ++k)
            dropKeys(child[k], parts, i + 1, fmt::format("{}[{}]", path, k), overridden, dropped);
    } else {
        dropKeys(child, parts, i + 1, path, overridden, dropped);
    }
}

Shot load(YAML::Node root, const std::string& name, const fs::path& baseDir, const std::vector<std::string>& overrides) {
    if (!root.IsDefined() || root.IsNull()) throw ShotError(name + ": the shot file is empty");
    std::map<std::string, std::string> paths;
    for (const auto& o : overrides) paths[applyOverride(root, o, name)] = o;
    // A --set that chooses a method (solver.method=dfsph on a WCSPH shot)
    // drops the file's keys of the other method, each named in a warning;
    // in the file itself, or given with --set, they stay errors.
    std::vector<std::string> warnings;
    for (const auto& [path, text] : paths) {
        const std::string chosen = text.substr(text.find('=') + 1);
        for (const auto& k : shotKeyTable().keys()) {
            if (k.needs.empty() || k.needs.compare(0, path.size() + 1, path + "=") != 0 ||
                k.needs.substr(path.size() + 1) == chosen)
                continue;
            std::vector<std::string> parts;
            std::stringstream ss(k.path);
            for (std::string part; std::getline(ss, part, '.');) parts.push_back(part);
            std::vector<std::string> dropped;
            dropKeys(root, parts, 0, "", paths, dropped);
            for (const auto& d : dropped)
                warnings.push_back(fmt::format("{}: {} is not used: it applies only to {} (--set {})", name, d, k.needs,
                                               text));
        }
    }
    Shot s = ShotParser(root, name, baseDir, paths).parse();
    s.warnings.insert(s.warnings.begin(), warnings.begin(), warnings.end());
    return s;
}

} // namespace

Box3 previewStage(const Shot& shot) {
    const SimParams& sim = shot.sim;
    const Box3& dom = sim.domain;
    Box3 b{{HUGE_VALF, HUGE_VALF, HUGE_VALF}, {-HUGE_VALF, -HUGE_VALF, -HUGE_VALF}};
    bool any = false;
    auto addPoint = [&](const float* x) {
        for (int a = 0; a < 3; ++a) b.min[a] = std::min(b.min[a], x[a]), b.max[a] = std::max(b.max[a], x[a]);
        any = true;
    };
    auto addBox = [&](const Box3& x) {
        addPoint(x.min);
        addPoint(x.max);
    };
    for (const auto& f : sim.fluids) {
        for (const Box3& x : f.boxSources) addBox(x);
        for (const FillSource& x : f.fills)
            if (x.shape) addBox(x.shape->bounds());
    }
    const double first = shot.frameTime(shot.firstFrame()), last = shot.frameTime(shot.lastFrame());
    for (const EmitterParams& e : sim.scene.emitters) {
        if (!(e.rate > 0)) continue;
        std::array<float, 3> c = e.center;
        if (e.shape == EmitterParams::Shape::Box) {
            addBox(e.box);
            for (int a = 0; a < 3; ++a) c[a] = 0.5f * (e.box.min[a] + e.box.max[a]);
        } else if (e.shape == EmitterParams::Shape::Disc) {
            const float lo[3] = {c[0] - e.radius, c[1] - e.radius, c[2] - e.radius};
            const float hi[3] = {c[0] + e.radius, c[1] + e.radius, c[2] + e.radius};
            addPoint(lo), addPoint(hi);
        } else if (e.mesh && !e.mesh->vertices.empty()) {
            const Box3 m = boundsOf(*e.mesh);
            addBox(m);
            for (int a = 0; a < 3; ++a) c[a] = 0.5f * (m.min[a] + m.max[a]);
        }
        // the stream's ballistic path from the emitter's centre, while it
        // lives and stays in the domain (fluid it meets bends it; this is
        // where a free stream goes)
        const double span = std::max(0.0, std::min(last, e.endSeconds) - std::max(first, e.startSeconds));
        const double life = e.lifetime > 0 ? std::min(e.lifetime, span) : span;
        for (int k = 1; k <= 32; ++k) {
            const float t = float(life * k / 32);
            float x[3];
            bool inside = true;
            for (int a = 0; a < 3; ++a) {
                x[a] = c[a] + e.velocity[a] * t + 0.5f * sim.gravity[a] * t * t;
                inside = inside && x[a] >= dom.min[a] && x[a] <= dom.max[a];
            }
            if (!inside) break;
            addPoint(x);
        }
    }
    for (const ColliderParams& c : sim.scene.colliders) {
        if (!c.shape) continue;
        const Box3 r = c.shape->bounds();
        for (int k = 0; k <= 8; ++k) {  // poses over the shot
            const Pose pose = c.motion.at(first + (last - first) * k / 8);
            for (int q = 0; q < 8; ++q) {
                const float l[3] = {q & 1 ? r.max[0] : r.min[0], q & 2 ? r.max[1] : r.min[1], q & 4 ? r.max[2] : r.min[2]};
                float w[3];
                pose.toWorld(l, w);
                addPoint(w);
            }
            if (!c.motion.animated()) break;
        }
    }
    if (!any) return dom;
    for (int a = 0; a < 3; ++a) b.min[a] = std::max(b.min[a], dom.min[a]), b.max[a] = std::min(b.max[a], dom.max[a]);
    for (int a = 0; a < 3; ++a)
        if (b.min[a] > b.max[a]) return dom;  // nothing of it inside the domain (an emitter outside, say)
    // fluid falls: down along gravity to the domain's wall there
    const float gl = std::sqrt(sim.gravity[0] * sim.gravity[0] + sim.gravity[1] * sim.gravity[1] +
                               sim.gravity[2] * sim.gravity[2]);
    for (int a = 0; a < 3; ++a) {
        const float up = gl > 0 ? -sim.gravity[a] / gl : 0.f;
        if (up > 0.5f) b.min[a] = dom.min[a];
        if (up < -0.5f) b.max[a] = dom.max[a];
    }
    float extent = 0;
    for (int a = 0; a < 3; ++a) extent = std::max(extent, b.max[a] - b.min[a]);
    const float margin = std::max(0.25f * extent, 4.f * sim.particleSpacing);
    for (int a = 0; a < 3; ++a)
        b.min[a] = std::max(b.min[a] - margin, dom.min[a]), b.max[a] = std::min(b.max[a] + margin, dom.max[a]);
    auto diagonal = [](const Box3& x) {
        double d2 = 0;
        for (int a = 0; a < 3; ++a) d2 += double(x.max[a] - x.min[a]) * (x.max[a] - x.min[a]);
        return std::sqrt(d2);
    };
    return 3.0 * diagonal(b) < diagonal(dom) ? b : dom;
}

bool stagedInDomain(const Shot& shot, const Box3& stage) {
    const Box3& d = shot.sim.domain;
    for (int a = 0; a < 3; ++a)
        if (stage.min[a] != d.min[a] || stage.max[a] != d.max[a]) return true;
    return false;
}

fs::path Shot::particlePath(int frame) const { return outputDir / expandFramePattern(outputs.particles, frame); }
fs::path Shot::logPath() const { return outputDir / outputs.log; }
std::vector<std::string> Shot::surfaceParts() const {
    if (sim.fluids.size() < 2 || !surface.separateFluids) return {""};
    std::vector<std::string> parts;
    for (const auto& f : sim.fluids) parts.push_back(f.name);
    return parts;
}

namespace {
/// "dir/name.$F4.ext" with "part." before the file name's frame token.
std::string withPart(const std::string& pattern, const std::string& part) {
    if (part.empty()) return pattern;
    const std::size_t slash = pattern.find_last_of('/');
    const std::size_t from = slash == std::string::npos ? 0 : slash + 1;
    const std::size_t at = std::min(pattern.find("$F", from), pattern.find('#', from));
    if (at != std::string::npos) return pattern.substr(0, at) + part + "." + pattern.substr(at);
    // the frame token is in a folder's name: "part" before the extension
    const std::size_t dot = pattern.find_last_of('.');
    if (dot == std::string::npos || dot < from) return pattern + "." + part;
    return pattern.substr(0, dot) + "." + part + pattern.substr(dot);
}
} // namespace

fs::path Shot::meshPath(int frame, const std::string& part) const {
    return outputDir / expandFramePattern(withPart(outputs.mesh, part), frame);
}
fs::path Shot::volumePath(int frame, const std::string& part) const {
    return outputDir / expandFramePattern(withPart(outputs.volume, part), frame);
}
fs::path Shot::surfaceLogPath() const { return outputDir / outputs.surfaceLog; }
fs::path Shot::previewPath(int frame) const { return outputDir / expandFramePattern(outputs.preview, frame); }
fs::path Shot::previewLogPath() const { return outputDir / outputs.previewLog; }
fs::path Shot::pointsPath(int frame) const {
    return outputs.points.empty() ? fs::path() : outputDir / expandFramePattern(outputs.points, frame);
}

std::string Shot::keysText(Affects a) const {
    std::string s;
    for (const auto& k : keys)
        if (k.spec->affects == a) s += k.path + "=" + k.value + "\n";
    return s;
}

Shot loadShotFromString(const std::string& yaml, const std::string& displayName, const fs::path& baseDir,
                        const std::vector<std::string>& overrides) {
    return load(parseYamlText(yaml, displayName), displayName, baseDir, overrides);
}

std::string faceList(uint8_t faces) {
    static const char* names[6] = {"x-", "x+", "y-", "y+", "z-", "z+"};
    std::vector<std::string> on;
    for (int b = 0; b < 6; ++b)
        if ((faces >> b) & 1) on.emplace_back(names[b]);
    return fmt::format("[{}]", fmt::join(on, ", "));
}

std::string axisList(uint8_t axes) {
    std::vector<std::string> on;
    for (int a = 0; a < 3; ++a)
        if ((axes >> a) & 1) on.emplace_back(1, "xyz"[a]);
    return fmt::format("[{}]", fmt::join(on, ", "));
}

Shot loadShot(const fs::path& file, const std::vector<std::string>& overrides) {
    Shot s = load(readYamlFile(file, "shot"), file.string(), fs::absolute(file).parent_path(), overrides);
    s.file = file;
    return s;
}

} // namespace sphfx
