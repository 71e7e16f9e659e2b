#include "shot.h"

#include "errors.h"
#include "frame_range.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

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

    Box3 box(const YAML::Node& n, const std::string& path) const {
        expectMap(n, path, {"min", "max"});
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
                           "surface", "outputs"});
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

    sim.domain = r.box(r.required(root, "", "domain"), "domain");
    if (root["gravity"]) r.vec3(root["gravity"], "gravity", sim.gravity);
    sim.particleSpacing = float(r.number(root, "", "particle_spacing", 0, 0.0, HUGE_VAL, true, true));

    // solver (read before fluids: the kernel ratio bounds nothing there, but
    // keeps the order of messages the order of the file's usual layout)
    if (YAML::Node s = root["solver"]; s.IsDefined() && !s.IsNull()) {
        r.expectMap(s, "solver", {"method", "cfl", "max_substeps", "kernel_ratio", "restitution", "wall_ghosts",
                                  "negative_pressure", "force_factor", "viscous_factor", "artificial_viscosity"});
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
        const std::string np = r.string(s, "solver", "negative_pressure", "clamp");
        if (np == "clamp") sp.negativePressure = NegativePressure::Clamp;
        else if (np == "allow") sp.negativePressure = NegativePressure::Allow;
        else r.fail(s["negative_pressure"], "solver.negative_pressure", fmt::format("unknown mode (got '{}', expected clamp or allow)", np));
    }

    const YAML::Node fluids = r.required(root, "", "fluids");
    if (!fluids.IsSequence() || fluids.size() == 0)
        r.fail(fluids, "fluids", fmt::format("wrong type (got {}, expected a list of at least one fluid)", Reader::show(fluids)));
    if (fluids.size() > 255) r.fail(fluids, "fluids", fmt::format("too many fluids (got {}, expected at most 255)", fluids.size()));
    std::set<std::string> names;
    for (std::size_t i = 0; i < fluids.size(); ++i) {
        const std::string p = fmt::format("fluids[{}]", i);
        const YAML::Node f = fluids[i];
        r.expectMap(f, p, {"name", "rest_density", "viscosity", "stiffness", "sources"});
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
                r.expectMap(src[k], sp, {"box"});
                if (!src[k]["box"]) r.fail(src[k], sp, "missing source shape (expected box)");
                const Box3 b = r.box(src[k]["box"], sp + ".box");
                for (int a = 0; a < 3; ++a)
                    if (b.min[a] < sim.domain.min[a] || b.max[a] > sim.domain.max[a])
                        r.fail(src[k]["box"], sp + ".box",
                               fmt::format("box reaches outside the domain along {} (got [{}, {}], expected within [{}, {}])",
                                           "xyz"[a], b.min[a], b.max[a], sim.domain.min[a], sim.domain.max[a]));
                fp.boxSources.push_back(b);
            }
        }
        sim.fluids.push_back(fp);
    }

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
