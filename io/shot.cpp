#include "shot.h"

#include "checkpoint.h"
#include "errors.h"
#include "frame_range.h"
#include "mesh_field.h"
#include "mesh_import.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

namespace sphfx {

namespace fs = std::filesystem;

namespace {

/// Validation context: knows the file name and which paths came from --set,
/// so every message can say where the bad value was written.
class Reader {
public:
    Reader(std::string file, std::map<std::string, std::string> overrides)
        : file_(std::move(file)), overrides_(std::move(overrides)) {}

    [[noreturn]] void fail(const YAML::Node& n, const std::string& path, const std::string& what) const {
        throw ShotError(fmt::format("{}: {}: {}", where(n, path), path, what));
    }

    std::string where(const YAML::Node& n, const std::string& path) const {
        for (const auto& [p, text] : overrides_)
            if (path == p || path.rfind(p + ".", 0) == 0 || path.rfind(p + "[", 0) == 0)
                return fmt::format("{} (--set {})", file_, text);
        const YAML::Mark m = n.Mark();
        if (m.is_null()) return file_;
        return fmt::format("{}:{}:{}", file_, m.line + 1, m.column + 1);  // yaml-cpp counts from 0
    }

    static std::string show(const YAML::Node& n) {
        if (!n.IsDefined() || n.IsNull()) return "nothing";
        if (n.IsScalar()) return "'" + n.Scalar() + "'";
        if (n.IsSequence()) return fmt::format("a list of {}", n.size());
        return "a map";
    }

    /// A map whose keys must all be in `allowed`.
    void expectMap(const YAML::Node& n, const std::string& path, std::initializer_list<const char*> allowed) const {
        if (!n.IsMap()) fail(n, path, fmt::format("wrong type (got {}, expected a map)", show(n)));
        std::set<std::string> ok(allowed.begin(), allowed.end());
        for (auto it = n.begin(); it != n.end(); ++it) {
            const std::string k = it->first.as<std::string>();
            if (!ok.count(k)) {
                std::string list;
                for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
                fail(it->first, join(path, k), fmt::format("unknown key (expected one of: {})", list));
            }
        }
    }

    static std::string join(const std::string& path, const std::string& key) {
        return path.empty() ? key : path + "." + key;
    }

    YAML::Node required(const YAML::Node& map, const std::string& path, const char* key) const {
        YAML::Node n = map[key];
        if (!n.IsDefined() || n.IsNull()) fail(map, join(path, key), "missing required key");
        return n;
    }

    double number(const YAML::Node& n, const std::string& path) const {
        if (!n.IsScalar()) fail(n, path, fmt::format("wrong type (got {}, expected a number)", show(n)));
        double v;
        try {
            v = n.as<double>();
        } catch (const YAML::Exception&) {
            fail(n, path, fmt::format("wrong type (got {}, expected a number)", show(n)));
        }
        if (!std::isfinite(v)) fail(n, path, fmt::format("not a finite number (got {})", show(n)));
        return v;
    }

    /// A number in [lo, hi] (or (lo, hi] with loOpen).
    double number(const YAML::Node& map, const std::string& path, const char* key, double dflt, double lo,
                  double hi, bool loOpen, bool isRequired = false) const {
        YAML::Node n = map[key];
        const std::string p = join(path, key);
        if (!n.IsDefined() || n.IsNull()) {
            if (isRequired) fail(map, p, "missing required key");
            return dflt;
        }
        const double v = number(n, p);
        const bool below = loOpen ? !(v > lo) : !(v >= lo);
        if (below || v > hi) {
            std::string range = hi == HUGE_VAL ? fmt::format("{} {}", loOpen ? ">" : ">=", lo)
                                               : fmt::format("in {}{}, {}]", loOpen ? "(" : "[", lo, hi);
            fail(n, p, fmt::format("out of range (got {}, expected {})", n.Scalar(), range));
        }
        return v;
    }

    int integer(const YAML::Node& map, const std::string& path, const char* key, int dflt, int lo, int hi) const {
        YAML::Node n = map[key];
        const std::string p = join(path, key);
        if (!n.IsDefined() || n.IsNull()) return dflt;
        long v;
        try {
            if (!n.IsScalar()) throw YAML::Exception(YAML::Mark::null_mark(), "");
            v = n.as<long>();
        } catch (const YAML::Exception&) {
            fail(n, p, fmt::format("wrong type (got {}, expected an integer)", show(n)));
        }
        if (v < lo || v > hi) fail(n, p, fmt::format("out of range (got {}, expected in [{}, {}])", v, lo, hi));
        return int(v);
    }

    bool boolean(const YAML::Node& map, const std::string& path, const char* key, bool dflt) const {
        YAML::Node n = map[key];
        if (!n.IsDefined() || n.IsNull()) return dflt;
        try {
            if (!n.IsScalar()) throw YAML::Exception(YAML::Mark::null_mark(), "");
            return n.as<bool>();
        } catch (const YAML::Exception&) {
            fail(n, join(path, key), fmt::format("wrong type (got {}, expected true or false)", show(n)));
        }
    }

    std::string string(const YAML::Node& map, const std::string& path, const char* key, const std::string& dflt,
                       bool isRequired = false) const {
        YAML::Node n = map[key];
        if (!n.IsDefined() || n.IsNull()) {
            if (isRequired) fail(map, join(path, key), "missing required key");
            return dflt;
        }
        if (!n.IsScalar()) fail(n, join(path, key), fmt::format("wrong type (got {}, expected a string)", show(n)));
        return n.Scalar();
    }

    void vec3(const YAML::Node& n, const std::string& path, float out[3]) const {
        if (!n.IsSequence() || n.size() != 3)
            fail(n, path, fmt::format("wrong type (got {}, expected a list of 3 numbers [x, y, z])", show(n)));
        for (int a = 0; a < 3; ++a) out[a] = float(number(n[a], fmt::format("{}[{}]", path, a)));
    }

    Box3 box(const YAML::Node& n, const std::string& path, bool checkKeys = true) const {
        if (checkKeys) expectMap(n, path, {"min", "max"});
        Box3 b;
        vec3(required(n, path, "min"), path + ".min", b.min);
        vec3(required(n, path, "max"), path + ".max", b.max);
        for (int a = 0; a < 3; ++a)
            if (!(b.max[a] > b.min[a]))
                fail(n["max"], path + ".max",
                     fmt::format("box is empty along {} (got min {} and max {}, expected max > min)", "xyz"[a],
                                 b.min[a], b.max[a]));
        return b;
    }

    std::array<float, 3> vec3(const YAML::Node& map, const std::string& path, const char* key,
                              std::array<float, 3> dflt) const {
        YAML::Node n = map[key];
        if (!n.IsDefined() || n.IsNull()) return dflt;
        std::array<float, 3> v;
        vec3(n, join(path, key), v.data());
        return v;
    }

    /// A unit vector from map[key] (default `dflt`), normalised; zero is an error.
    std::array<float, 3> direction(const YAML::Node& map, const std::string& path, const char* key,
                                   std::array<float, 3> dflt, const char* what) const {
        std::array<float, 3> v = vec3(map, path, key, dflt);
        const float l = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (!(l > 0)) fail(map[key], join(path, key), fmt::format("zero vector (expected {})", what));
        for (float& c : v) c /= l;
        return v;
    }

    /// A constant (number or [x, y, z]) or keyframes: a list of
    /// {frame: F, value: V}, frames increasing; frames become seconds.
    template <int N>
    Track<N> track(const YAML::Node& n, const std::string& path, double fps, int firstFrame) const {
        auto value = [&](const YAML::Node& v, const std::string& p) {
            std::array<float, N> a;
            if constexpr (N == 1) a[0] = float(number(v, p));
            else vec3(v, p, a.data());
            return a;
        };
        Track<N> t;
        const bool keyed = n.IsSequence() && n.size() > 0 && n[0].IsMap();
        if (!keyed) return Track<N>::constant(value(n, path));
        for (std::size_t k = 0; k < n.size(); ++k) {
            const std::string p = fmt::format("{}[{}]", path, k);
            expectMap(n[k], p, {"frame", "value"});
            const double f = number(required(n[k], p, "frame"), p + ".frame");
            const double time = (f - firstFrame) / fps;
            if (!t.times.empty() && !(time > t.times.back()))
                fail(n[k]["frame"], p + ".frame", fmt::format("keyframes must have increasing frames (got {} after {})",
                                                              f, t.times.back() * fps + firstFrame));
            t.times.push_back(time);
            t.values.push_back(value(required(n[k], p, "value"), p + ".value"));
        }
        if (t.times.empty()) fail(n, path, "no keyframes (expected a value or a list of {frame, value})");
        return t;
    }

    MeshTransform transform(const YAML::Node& map, const std::string& path) const {
        MeshTransform t;
        YAML::Node n = map["transform"];
        if (!n.IsDefined() || n.IsNull()) return t;
        const std::string p = path + ".transform";
        expectMap(n, p, {"translate", "rotate", "scale"});
        t.translate = vec3(n, p, "translate", t.translate);
        t.rotateDegrees = vec3(n, p, "rotate", t.rotateDegrees);
        if (YAML::Node sc = n["scale"]; sc.IsDefined() && !sc.IsNull()) {
            if (sc.IsScalar()) {
                const float k = float(number(sc, p + ".scale"));
                t.scale = {k, k, k};
            } else {
                vec3(sc, p + ".scale", t.scale.data());
            }
            for (float k : t.scale)
                if (k == 0.f) fail(sc, p + ".scale", "a zero scale flattens the mesh (expected non-zero factors)");
        }
        return t;
    }

private:
    std::string file_;
    std::map<std::string, std::string> overrides_;
};

/// Apply "a.b.c=value" to the tree; returns the canonical path ("fluids[0].viscosity").
std::string applyOverride(YAML::Node root, const std::string& text, const std::string& file) {
    const auto eq = text.find('=');
    if (eq == std::string::npos || eq == 0)
        throw ShotError(fmt::format("{} (--set {}): expected key.path=value", file, text));
    const std::string key = text.substr(0, eq), value = text.substr(eq + 1);
    std::vector<std::string> parts;
    std::stringstream ss(key);
    for (std::string p; std::getline(ss, p, '.');) {
        if (p.empty()) throw ShotError(fmt::format("{} (--set {}): empty component in key path", file, text));
        parts.push_back(p);
    }
    YAML::Node cur = root;
    std::string canon;
    for (std::size_t i = 0; i < parts.size(); ++i) {
        const std::string& p = parts[i];
        const bool last = i + 1 == parts.size();
        if (cur.IsSequence()) {
            std::size_t idx = cur.size();
            char* end = nullptr;
            const unsigned long v = std::strtoul(p.c_str(), &end, 10);
            if (end && *end == '\0') idx = v;
            else
                for (std::size_t k = 0; k < cur.size(); ++k)
                    if (cur[k].IsMap() && cur[k]["name"] && cur[k]["name"].Scalar() == p) idx = k;
            if (idx >= cur.size())
                throw ShotError(fmt::format("{} (--set {}): {}: no list item '{}' (the list has {} item(s))", file,
                                            text, canon, p, cur.size()));
            canon += fmt::format("[{}]", idx);
            if (last) {
                cur[idx] = YAML::Load(value);
                break;
            }
            cur.reset(cur[idx]);
        } else {
            if (!cur.IsMap() && cur.IsDefined() && !cur.IsNull())
                throw ShotError(fmt::format("{} (--set {}): {} is not a map", file, text, canon));
            canon += (canon.empty() ? "" : ".") + p;
            if (last) {
                cur[p] = YAML::Load(value);
                break;
            }
            YAML::Node next = cur[p];
            if (!next.IsDefined() || next.IsNull()) {
                cur[p] = YAML::Node(YAML::NodeType::Map);
                next = cur[p];
            }
            cur.reset(next);
        }
    }
    return canon;
}

Shot parse(const YAML::Node& root, const std::string& name, const fs::path& baseDir,
           const std::map<std::string, std::string>& overridePaths) {
    Reader r(name, overridePaths);
    r.expectMap(root, "", {"frames", "fps", "output", "domain", "gravity", "particle_spacing", "fluids", "solver",
                           "surface", "outputs", "colliders", "forces"});
    Shot shot;
    shot.file = name;

    {  // frames
        const YAML::Node n = r.required(root, "", "frames");
        if (!n.IsScalar()) r.fail(n, "frames", fmt::format("wrong type (got {}, expected a frame range such as 1-48)", Reader::show(n)));
        shot.framesText = n.Scalar();
        try {
            shot.frames = parseFrameRange(shot.framesText);
        } catch (const std::invalid_argument& e) {
            r.fail(n, "frames", fmt::format("{} (got '{}', expected e.g. 1-48, 1-48x2 or 5,7,9-12)", e.what(), shot.framesText));
        }
    }
    SimParams& sim = shot.sim;
    sim.fps = r.number(root, "", "fps", 24.0, 0.0, 10000.0, true);
    const std::string out = r.string(root, "", "output", "", true);
    if (out.empty()) r.fail(root["output"], "output", "empty output folder (expected a path)");
    shot.outputDir = fs::absolute(baseDir / out).lexically_normal();

    {
        const YAML::Node d = r.required(root, "", "domain");
        r.expectMap(d, "domain", {"min", "max", "open", "periodic", "no_slip", "wall_velocity"});
        sim.domain = r.box(d, "domain", false);
        auto faceBit = [&](const YAML::Node& n, const std::string& path) {
            const char* names[6] = {"x-", "x+", "y-", "y+", "z-", "z+"};
            const std::string face = n.IsScalar() ? n.Scalar() : "";
            for (int b = 0; b < 6; ++b)
                if (face == names[b]) return b;
            r.fail(n, path, fmt::format("unknown face (got {}, expected one of x-, x+, y-, y+, z-, z+)", Reader::show(n)));
        };
        if (YAML::Node o = d["open"]; o.IsDefined() && !o.IsNull()) {
            if (!o.IsSequence()) r.fail(o, "domain.open", fmt::format("wrong type (got {}, expected a list of faces such as [y-, x+])", Reader::show(o)));
            for (std::size_t k = 0; k < o.size(); ++k)
                sim.scene.openFaces |= uint8_t(1u << faceBit(o[k], fmt::format("domain.open[{}]", k)));
        }
        if (YAML::Node pn = d["periodic"]; pn.IsDefined() && !pn.IsNull()) {
            if (!pn.IsSequence()) r.fail(pn, "domain.periodic", fmt::format("wrong type (got {}, expected a list of axes such as [x, z])", Reader::show(pn)));
            for (std::size_t k = 0; k < pn.size(); ++k) {
                const std::string q = fmt::format("domain.periodic[{}]", k);
                const std::string ax = pn[k].IsScalar() ? pn[k].Scalar() : "";
                const int a = ax == "x" ? 0 : ax == "y" ? 1 : ax == "z" ? 2 : -1;
                if (a < 0) r.fail(pn[k], q, fmt::format("unknown axis (got {}, expected x, y or z)", Reader::show(pn[k])));
                if ((sim.scene.openFaces >> (2 * a)) & 3)
                    r.fail(pn[k], q, fmt::format("axis {} is periodic, so its faces cannot also be open", ax));
                sim.scene.periodicAxes |= uint8_t(1u << a);
            }
        }
        if (YAML::Node ns = d["no_slip"]; ns.IsDefined() && !ns.IsNull()) {
            if (!ns.IsSequence()) r.fail(ns, "domain.no_slip", fmt::format("wrong type (got {}, expected a list of faces such as [y-])", Reader::show(ns)));
            for (std::size_t k = 0; k < ns.size(); ++k) {
                const std::string q = fmt::format("domain.no_slip[{}]", k);
                const int b = faceBit(ns[k], q);
                if ((sim.scene.openFaces >> b) & 1 || (sim.scene.periodicAxes >> (b / 2)) & 1)
                    r.fail(ns[k], q, "an open or periodic face is not a wall");
                sim.scene.noSlipFaces |= uint8_t(1u << b);
            }
        }
        if (YAML::Node wv = d["wall_velocity"]; wv.IsDefined() && !wv.IsNull()) {
            if (!wv.IsMap()) r.fail(wv, "domain.wall_velocity", fmt::format("wrong type (got {}, expected a map such as {{y+: [0.1, 0, 0]}})", Reader::show(wv)));
            for (auto it = wv.begin(); it != wv.end(); ++it) {
                const std::string q = "domain.wall_velocity." + it->first.as<std::string>();
                const int b = faceBit(it->first, q);
                if (!((sim.scene.noSlipFaces >> b) & 1))
                    r.fail(it->first, q, "only a no_slip wall drags the fluid along (list the face in domain.no_slip)");
                float v[3];
                r.vec3(it->second, q, v);
                if (v[b / 2] != 0.f)
                    r.fail(it->second, q, fmt::format("a wall slides along itself: the {} component must be 0", "xyz"[b / 2]));
                sim.scene.wallVelocity[std::size_t(b)] = {v[0], v[1], v[2]};
            }
        }
    }
    if (root["gravity"]) r.vec3(root["gravity"], "gravity", sim.gravity);
    sim.particleSpacing = float(r.number(root, "", "particle_spacing", 0, 0.0, HUGE_VAL, true, true));

    // solver (read before fluids: the kernel ratio bounds nothing there, but
    // keeps the order of messages the order of the file's usual layout)
    if (YAML::Node s = root["solver"]; s.IsDefined() && !s.IsNull()) {
        r.expectMap(s, "solver", {"method", "cfl", "max_substeps", "max_substeps_policy", "kernel_ratio", "restitution",
                                  "wall_ghosts", "negative_pressure", "force_factor", "viscous_factor",
                                  "artificial_viscosity"});
        SolverParams& sp = sim.solver;
        sp.method = r.string(s, "solver", "method", sp.method);
        if (sp.method != "wcsph")
            r.fail(s["method"], "solver.method", fmt::format("unknown solver (got '{}', expected wcsph)", sp.method));
        sp.cfl = r.number(s, "solver", "cfl", sp.cfl, 0.0, 1.0, true);
        sp.forceFactor = r.number(s, "solver", "force_factor", sp.forceFactor, 0.0, 1.0, true);
        sp.viscousFactor = r.number(s, "solver", "viscous_factor", sp.viscousFactor, 0.0, 1.0, true);
        sp.artificialViscosity = r.number(s, "solver", "artificial_viscosity", sp.artificialViscosity, 0.0, 1.0, false);
        sp.maxSubsteps = r.integer(s, "solver", "max_substeps", sp.maxSubsteps, 1, 100000000);
        sp.kernelRatio = float(r.number(s, "solver", "kernel_ratio", sp.kernelRatio, 1.0, 4.0, false));
        sp.restitution = float(r.number(s, "solver", "restitution", sp.restitution, 0.0, 1.0, false));
        sp.wallGhosts = r.boolean(s, "solver", "wall_ghosts", sp.wallGhosts);
        const std::string pol = r.string(s, "solver", "max_substeps_policy", "error");
        if (pol == "stretch") sp.stretchSubsteps = true;
        else if (pol != "error")
            r.fail(s["max_substeps_policy"], "solver.max_substeps_policy",
                   fmt::format("unknown policy (got '{}', expected error or stretch)", pol));
        const std::string np = r.string(s, "solver", "negative_pressure", "clamp");
        if (np == "clamp") sp.negativePressure = NegativePressure::Clamp;
        else if (np == "allow") sp.negativePressure = NegativePressure::Allow;
        else r.fail(s["negative_pressure"], "solver.negative_pressure", fmt::format("unknown mode (got '{}', expected clamp or allow)", np));
    }

    const float spacing = sim.particleSpacing;
    const int firstFrame = shot.frames.front();
    for (int a = 0; a < 3; ++a)
        if ((sim.scene.periodicAxes >> a) & 1 && double(sim.domain.max[a]) - sim.domain.min[a] < 2.0 * sim.kernelRadius())
            r.fail(root["domain"]["periodic"], "domain.periodic",
                   fmt::format("the domain is {} m along {}, less than two kernel radii ({} m): too short to wrap",
                               double(sim.domain.max[a]) - sim.domain.min[a], "xyz"[a], 2 * sim.kernelRadius()));
    YAML::Emitter sceneText;  // canonical scene blocks + mesh hashes -> sceneKey
    sceneText << YAML::Flow << YAML::BeginSeq << (root["domain"]["open"] ? root["domain"]["open"] : YAML::Node());
    // Import a mesh named by map[key] (a file path, relative to the shot).
    auto loadMesh = [&](const YAML::Node& map, const std::string& path, const char* key) {
        const std::string file = r.string(map, path, key, "", true);
        const fs::path abs = fs::absolute(baseDir / file).lexically_normal();
        ImportedMesh m;
        try {
            m = importMesh(abs, r.transform(map, path));
        } catch (const MeshError& e) {
            r.fail(map[key], Reader::join(path, key), e.what());
        }
        ShotMeshInfo info;
        info.key = Reader::join(path, key);
        info.file = abs.string();
        info.fileHash = hex64(hashFile(abs));
        info.triangles = m.report.triangles;
        info.degenerateDropped = m.report.degenerateDropped;
        info.boundaryEdges = m.report.boundaryEdges;
        info.nonManifoldEdges = m.report.nonManifoldEdges;
        info.closed = m.report.closed;
        info.reversed = m.report.reversed;
        info.volume = m.report.volume;
        sceneText << info.fileHash;
        const std::string where = r.where(map[key], info.key);
        if (m.report.degenerateDropped)
            shot.warnings.push_back(fmt::format("{}: {}: {}: dropped {} zero-area triangle(s)", where, info.key, file,
                                                m.report.degenerateDropped));
        if (m.report.reversed)
            shot.warnings.push_back(fmt::format("{}: {}: {}: the mesh was inside-out; its faces were reversed", where,
                                                info.key, file));
        shot.meshes.push_back(info);
        return m;
    };
    auto levelSet = [&](TriangleMesh mesh, float voxel, float band) {
        auto f = std::make_shared<const LazyMeshLevelSet>(std::move(mesh), voxel, band);
        shot.meshes.back().field = f;
        return f;
    };

    const YAML::Node fluids = r.required(root, "", "fluids");
    if (!fluids.IsSequence() || fluids.size() == 0)
        r.fail(fluids, "fluids", fmt::format("wrong type (got {}, expected a list of at least one fluid)", Reader::show(fluids)));
    if (fluids.size() > 255) r.fail(fluids, "fluids", fmt::format("too many fluids (got {}, expected at most 255)", fluids.size()));
    std::set<std::string> names;
    for (std::size_t i = 0; i < fluids.size(); ++i) {
        const std::string p = fmt::format("fluids[{}]", i);
        const YAML::Node f = fluids[i];
        r.expectMap(f, p, {"name", "rest_density", "viscosity", "stiffness", "sources", "emitters"});
        FluidParams fp;
        fp.name = r.string(f, p, "name", fmt::format("fluid{}", i));
        if (!names.insert(fp.name).second) r.fail(f["name"], p + ".name", fmt::format("duplicate fluid name (got '{}')", fp.name));
        fp.restDensity = float(r.number(f, p, "rest_density", 0, 0.0, HUGE_VAL, true, true));
        fp.viscosity = float(r.number(f, p, "viscosity", 0, 0.0, HUGE_VAL, false, true));
        fp.stiffness = float(r.number(f, p, "stiffness", 0, 0.0, HUGE_VAL, true, true));
        const YAML::Node src = f["sources"];
        if (src.IsDefined() && !src.IsNull()) {
            if (!src.IsSequence()) r.fail(src, p + ".sources", fmt::format("wrong type (got {}, expected a list)", Reader::show(src)));
            for (std::size_t k = 0; k < src.size(); ++k) {
                const std::string sp = fmt::format("{}.sources[{}]", p, k);
                r.expectMap(src[k], sp, {"box", "sphere", "mesh"});
                if (src[k].size() != 1)
                    r.fail(src[k], sp, "expected exactly one source shape (box, sphere or mesh)");
                sceneText << src[k];
                if (YAML::Node sph = src[k]["sphere"]) {
                    const std::string q = sp + ".sphere";
                    r.expectMap(sph, q, {"center", "radius"});
                    std::array<float, 3> c;
                    r.vec3(r.required(sph, q, "center"), q + ".center", c.data());
                    const float rad = float(r.number(sph, q, "radius", 0, 0.0, HUGE_VAL, true, true));
                    FillSource fs{std::make_shared<SphereField>(c, rad)};
                    fs.volume = 4.0 / 3.0 * 3.14159265358979 * rad * rad * rad;
                    fp.fills.push_back(fs);
                    continue;
                }
                if (YAML::Node mn = src[k]["mesh"]) {
                    const std::string q = sp + ".mesh";
                    r.expectMap(mn, q, {"file", "transform", "level", "height", "winding_number"});
                    const bool winding = r.boolean(mn, q, "winding_number", false);
                    ImportedMesh m = loadMesh(mn, q, "file");
                    if (!m.report.closed && !winding)
                        r.fail(mn["file"], q + ".file",
                               fmt::format("{}: the mesh is not closed ({} boundary edge(s), {} non-manifold edge(s)), so "
                                           "it has no inside to fill; close it, or set winding_number: true to fill "
                                           "where its generalised winding number exceeds 1/2",
                                           mn["file"].Scalar(), m.report.boundaryEdges, m.report.nonManifoldEdges));
                    if (mn["level"] && mn["height"])
                        r.fail(mn, q, "give either level (a fraction of the mesh's height) or height (metres), not both");
                    const Box3 mb = boundsOf(m.mesh);
                    const float lo = mb.min[1], hi = mb.max[1];
                    const double level = r.number(mn, q, "level", 1.0, 0.0, 1.0, false);
                    FillSource fs;
                    fs.levelY = mn["height"] ? float(r.number(mn, q, "height", 0, -HUGE_VAL, HUGE_VAL, false))
                                             : float(lo + level * (hi - lo));
                    double bboxVolume = 1;
                    for (int a = 0; a < 3; ++a) bboxVolume *= double(mb.max[a]) - mb.min[a];
                    // an open mesh's volume is not defined: its box bounds it
                    fs.volume = (m.report.closed ? m.report.volume : bboxVolume) *
                                std::clamp(double(fs.levelY - lo) / double(hi - lo), 0.0, 1.0);
                    if (winding)
                        fs.shape = std::make_shared<WindingNumberField>(std::move(m.mesh));
                    else
                        fs.shape = levelSet(std::move(m.mesh), 0.5f * spacing, 2.f * spacing);
                    fp.fills.push_back(fs);
                    continue;
                }
                const Box3 b = r.box(src[k]["box"], sp + ".box");
                for (int a = 0; a < 3; ++a)
                    if (b.min[a] < sim.domain.min[a] || b.max[a] > sim.domain.max[a])
                        r.fail(src[k]["box"], sp + ".box",
                               fmt::format("box reaches outside the domain along {} (got [{}, {}], expected within [{}, {}])",
                                           "xyz"[a], b.min[a], b.max[a], sim.domain.min[a], sim.domain.max[a]));
                fp.boxSources.push_back(b);
            }
        }
        const YAML::Node ems = f["emitters"];
        if (ems.IsDefined() && !ems.IsNull()) {
            if (!ems.IsSequence()) r.fail(ems, p + ".emitters", fmt::format("wrong type (got {}, expected a list)", Reader::show(ems)));
            for (std::size_t k = 0; k < ems.size(); ++k) {
                const std::string q = fmt::format("{}.emitters[{}]", p, k);
                const YAML::Node en = ems[k];
                r.expectMap(en, q, {"shape", "center", "normal", "radius", "box", "mesh", "transform", "rate", "velocity",
                                    "jitter", "lifetime", "start_frame", "end_frame", "seed"});
                sceneText << en;
                EmitterParams e;
                e.fluid = uint8_t(i);
                const std::string shape = r.string(en, q, "shape", "", true);
                if (shape == "disc") {
                    e.shape = EmitterParams::Shape::Disc;
                    r.vec3(r.required(en, q, "center"), q + ".center", e.center.data());
                    e.normal = r.direction(en, q, "normal", e.normal, "the disc's normal direction");
                    e.radius = float(r.number(en, q, "radius", 0, 0.0, HUGE_VAL, true, true));
                } else if (shape == "box") {
                    e.shape = EmitterParams::Shape::Box;
                    e.box = r.box(r.required(en, q, "box"), q + ".box");
                } else if (shape == "mesh") {
                    e.shape = EmitterParams::Shape::Mesh;
                    ImportedMesh m = loadMesh(en, q, "mesh");
                    e.mesh = std::make_shared<TriangleMesh>(std::move(m.mesh));
                } else {
                    r.fail(en["shape"], q + ".shape", fmt::format("unknown emitter shape (got '{}', expected disc, box or mesh)", shape));
                }
                if (shape != "mesh" && en["transform"])
                    r.fail(en["transform"], q + ".transform", "only a mesh emitter has a transform");
                e.rate = r.number(en, q, "rate", 0, 0.0, 1e12, false, true);
                e.velocity = r.vec3(en, q, "velocity", e.velocity);
                e.jitter = float(r.number(en, q, "jitter", 0, 0.0, HUGE_VAL, false));
                e.lifetime = r.number(en, q, "lifetime", 0, 0.0, HUGE_VAL, false);
                const double sf = r.number(en, q, "start_frame", firstFrame, -HUGE_VAL, HUGE_VAL, false);
                e.startSeconds = (sf - firstFrame) / sim.fps;
                if (en["end_frame"]) {
                    const double ef = r.number(en, q, "end_frame", 0, -HUGE_VAL, HUGE_VAL, false);
                    if (!(ef > sf)) r.fail(en["end_frame"], q + ".end_frame", fmt::format("not after start_frame (got {}, start_frame {})", ef, sf));
                    e.endSeconds = (ef - firstFrame) / sim.fps;
                }
                e.seed = uint64_t(r.integer(en, q, "seed", 1, 0, std::numeric_limits<int>::max()));
                if (e.shape == EmitterParams::Shape::Disc && e.rate > 0) {
                    // A disc stream holds area x normal speed / s^3 particles per
                    // second at rest density; much more packs them too densely.
                    const double vn = std::fabs(double(e.velocity[0]) * e.normal[0] + double(e.velocity[1]) * e.normal[1] +
                                                double(e.velocity[2]) * e.normal[2]);
                    const double holds = 3.14159265358979 * double(e.radius) * e.radius * vn / (double(spacing) * spacing * spacing);
                    if (e.rate > 1.5 * holds)
                        shot.warnings.push_back(fmt::format(
                            "{}: {}.rate: {} particles/s into a disc stream that holds {:.0f}/s at the particle spacing "
                            "(area x normal speed / spacing^3): the particles start {:.1f}x too densely packed and are "
                            "pushed apart violently; lower the rate or raise the velocity along the normal",
                            r.where(en["rate"], q + ".rate"), q, e.rate, holds, holds > 0 ? e.rate / holds : HUGE_VAL));
                }
                sim.scene.emitters.push_back(e);
            }
        }
        sim.fluids.push_back(fp);
    }

    // colliders
    if (YAML::Node cs = root["colliders"]; cs.IsDefined() && !cs.IsNull()) {
        if (!cs.IsSequence()) r.fail(cs, "colliders", fmt::format("wrong type (got {}, expected a list)", Reader::show(cs)));
        for (std::size_t k = 0; k < cs.size(); ++k) {
            const std::string q = fmt::format("colliders[{}]", k);
            const YAML::Node cn = cs[k];
            r.expectMap(cn, q, {"name", "mesh", "transform", "motion", "restitution", "friction", "voxel_size", "swept"});
            sceneText << cn;
            ColliderParams c;
            c.name = r.string(cn, q, "name", fmt::format("collider{}", k));
            ImportedMesh m = loadMesh(cn, q, "mesh");
            if (!m.report.closed)
                shot.warnings.push_back(fmt::format(
                    "{}: {}.mesh: the collider mesh is not closed ({} boundary edge(s), {} non-manifold edge(s)); its "
                    "inside may be wrong, but fluid is still kept on the side it comes from",
                    r.where(cn["mesh"], q + ".mesh"), q, m.report.boundaryEdges, m.report.nonManifoldEdges));
            c.restitution = float(r.number(cn, q, "restitution", 0, 0.0, 1.0, false));
            c.friction = float(r.number(cn, q, "friction", 0, 0.0, HUGE_VAL, false));
            c.sweptPath = r.boolean(cn, q, "swept", true);
            const float voxel = float(r.number(cn, q, "voxel_size", 0.5 * spacing, 0.0, HUGE_VAL, true));
            if (voxel > spacing)
                r.fail(cn["voxel_size"], q + ".voxel_size", fmt::format("coarser than the particle spacing (got {} m, expected <= {} m): thin parts would vanish", voxel, spacing));
            // exact distances over a substep's reach: margin (s/2) + h + a voxel
            c.shape = levelSet(std::move(m.mesh), voxel, 0.5f * spacing + sim.kernelRadius() + voxel);
            if (YAML::Node mo = cn["motion"]; mo.IsDefined() && !mo.IsNull()) {
                const std::string mq = q + ".motion";
                r.expectMap(mo, mq, {"pivot", "translate", "rotate"});
                c.motion.pivot = r.vec3(mo, mq, "pivot", c.motion.pivot);
                if (mo["translate"]) c.motion.translate = r.track<3>(mo["translate"], mq + ".translate", sim.fps, firstFrame);
                if (mo["rotate"]) c.motion.rotateDegrees = r.track<3>(mo["rotate"], mq + ".rotate", sim.fps, firstFrame);
            }
            sim.scene.colliders.push_back(c);
        }
    }

    // forces
    if (YAML::Node fs = root["forces"]; fs.IsDefined() && !fs.IsNull()) {
        if (!fs.IsSequence()) r.fail(fs, "forces", fmt::format("wrong type (got {}, expected a list)", Reader::show(fs)));
        for (std::size_t k = 0; k < fs.size(); ++k) {
            const std::string q = fmt::format("forces[{}]", k);
            const YAML::Node fn = fs[k];
            sceneText << fn;
            const std::string type = fn.IsMap() ? r.string(fn, q, "type", "", true) : "";
            ForceParams f;
            if (type == "acceleration") {
                r.expectMap(fn, q, {"type", "value"});
                f.kind = ForceParams::Kind::Acceleration;
                f.vector = r.track<3>(r.required(fn, q, "value"), q + ".value", sim.fps, firstFrame);
            } else if (type == "wind") {
                r.expectMap(fn, q, {"type", "velocity", "drag", "turbulence"});
                f.kind = ForceParams::Kind::Wind;
                f.vector = r.track<3>(r.required(fn, q, "velocity"), q + ".velocity", sim.fps, firstFrame);
                f.strength = r.track<1>(r.required(fn, q, "drag"), q + ".drag", sim.fps, firstFrame);
                if (YAML::Node t = fn["turbulence"]; t.IsDefined() && !t.IsNull()) {
                    const std::string tq = q + ".turbulence";
                    r.expectMap(t, tq, {"amplitude", "scale", "period"});
                    f.turbulence = float(r.number(t, tq, "amplitude", 0, 0.0, HUGE_VAL, false, true));
                    f.turbulenceScale = float(r.number(t, tq, "scale", 0, 0.0, HUGE_VAL, true, true));
                    f.turbulencePeriod = float(r.number(t, tq, "period", 1.0, 0.0, HUGE_VAL, true));
                }
            } else if (type == "vortex") {
                r.expectMap(fn, q, {"type", "center", "axis", "strength", "radius", "inward", "lift"});
                f.kind = ForceParams::Kind::Vortex;
                r.vec3(r.required(fn, q, "center"), q + ".center", f.center.data());
                f.axis = r.direction(fn, q, "axis", f.axis, "the vortex axis direction");
                f.strength = r.track<1>(r.required(fn, q, "strength"), q + ".strength", sim.fps, firstFrame);
                f.radius = float(r.number(fn, q, "radius", 0, 0.0, HUGE_VAL, true, true));
                f.inward = float(r.number(fn, q, "inward", 0, -HUGE_VAL, HUGE_VAL, false));
                f.lift = float(r.number(fn, q, "lift", 0, -HUGE_VAL, HUGE_VAL, false));
            } else {
                r.fail(fn.IsMap() ? fn["type"] : fn, q + ".type",
                       fmt::format("unknown force (got {}, expected acceleration, wind or vortex)",
                                   fn.IsMap() ? Reader::show(fn["type"]) : Reader::show(fn)));
            }
            sim.scene.forces.push_back(f);
        }
    }
    sceneText << YAML::EndSeq;
    shot.sceneKey = sceneText.c_str();

    {  // surface
        const float s = sim.particleSpacing;
        ShotSurface& sf = shot.surface;
        sf.voxelSize = 0.5f * s;
        sf.kernelRadius = 2.f * s;
        if (YAML::Node n = root["surface"]; n.IsDefined() && !n.IsNull()) {
            r.expectMap(n, "surface", {"voxel_size", "kernel_radius", "iso", "smoothing", "velocity"});
            sf.voxelSize = float(r.number(n, "surface", "voxel_size", sf.voxelSize, 0.0, HUGE_VAL, true));
            sf.kernelRadius = float(r.number(n, "surface", "kernel_radius", sf.kernelRadius, 0.0, HUGE_VAL, true));
            sf.iso = float(r.number(n, "surface", "iso", 0.0, 0.0, 1.0, true));
            if (n["iso"] && sf.iso >= 1.f)
                r.fail(n["iso"], "surface.iso", fmt::format("out of range (got {}, expected in (0, 1))", sf.iso));
            sf.smoothing = r.integer(n, "surface", "smoothing", 0, 0, 100);
            sf.velocity = r.boolean(n, "surface", "velocity", false);
            if (sf.kernelRadius > 8 * 8 * sf.voxelSize)
                r.fail(n, "surface.kernel_radius", fmt::format("more than 64 voxels (got {} m with voxel_size {} m)",
                                                               sf.kernelRadius, sf.voxelSize));
            if (sf.kernelRadius < sf.voxelSize)
                r.fail(n, "surface.kernel_radius", fmt::format("smaller than one voxel (got {} m, voxel_size {} m, expected >= voxel_size)",
                                                               sf.kernelRadius, sf.voxelSize));
        }
    }

    if (YAML::Node o = root["outputs"]; o.IsDefined() && !o.IsNull()) {
        r.expectMap(o, "outputs", {"particles", "log", "mesh", "volume", "surface_log"});
        shot.outputs.particles = r.string(o, "outputs", "particles", shot.outputs.particles);
        shot.outputs.log = r.string(o, "outputs", "log", shot.outputs.log);
        shot.outputs.mesh = r.string(o, "outputs", "mesh", shot.outputs.mesh);
        shot.outputs.volume = r.string(o, "outputs", "volume", shot.outputs.volume);
        shot.outputs.surfaceLog = r.string(o, "outputs", "surface_log", shot.outputs.surfaceLog);
        for (const char* key : {"particles", "mesh", "volume"}) {
            const std::string& pat = key[0] == 'p' ? shot.outputs.particles : key[0] == 'm' ? shot.outputs.mesh : shot.outputs.volume;
            if (!hasFrameToken(pat))
                r.fail(o[key] ? o[key] : o, std::string("outputs.") + key,
                       fmt::format("pattern has no frame token, every frame would overwrite one file (got '{}', expected "
                                   "e.g. name.$F4.ext or name.####.ext)", pat));
        }
    }
    return shot;
}

Shot load(YAML::Node root, const std::string& name, const fs::path& baseDir, const std::vector<std::string>& overrides) {
    if (!root.IsDefined() || root.IsNull()) throw ShotError(name + ": the shot file is empty");
    std::map<std::string, std::string> paths;
    for (const auto& o : overrides) paths[applyOverride(root, o, name)] = o;
    return parse(root, name, baseDir, paths);
}

YAML::Node loadYaml(const std::string& text, const std::string& name) {
    try {
        return YAML::Load(text);
    } catch (const YAML::ParserException& e) {
        throw ShotError(fmt::format("{}:{}:{}: YAML syntax error: {}", name, e.mark.line + 1, e.mark.column + 1, e.msg));
    }
}

} // namespace

fs::path Shot::particlePath(int frame) const { return outputDir / expandFramePattern(outputs.particles, frame); }
fs::path Shot::logPath() const { return outputDir / outputs.log; }
fs::path Shot::meshPath(int frame) const { return outputDir / expandFramePattern(outputs.mesh, frame); }
fs::path Shot::volumePath(int frame) const { return outputDir / expandFramePattern(outputs.volume, frame); }
fs::path Shot::surfaceLogPath() const { return outputDir / outputs.surfaceLog; }

Shot loadShotFromString(const std::string& yaml, const std::string& displayName, const fs::path& baseDir,
                        const std::vector<std::string>& overrides) {
    return load(loadYaml(yaml, displayName), displayName, baseDir, overrides);
}

Shot loadShot(const fs::path& file, const std::vector<std::string>& overrides) {
    std::ifstream in(file, std::ios::binary);
    if (!in) throw ShotError(fmt::format("{}: cannot open shot file ({})", file.string(), std::strerror(errno)));
    std::stringstream ss;
    ss << in.rdbuf();
    Shot s = load(loadYaml(ss.str(), file.string()), file.string(), fs::absolute(file).parent_path(), overrides);
    s.file = file;
    return s;
}

} // namespace sphfx
