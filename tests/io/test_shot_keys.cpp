// The one table of shot keys: every key the reader reads is in it, every key
// in it is read, a changed key makes stale exactly the stages it affects, a
// key nobody reads is an error naming why, and the README's table is it.
#include "errors.h"
#include "shot.h"
#include "shot_keys.h"
#include "sim_stage.h"
#include "preview_stage.h"
#include "surface_stage.h"
#include "yaml_reader.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

using namespace sphfx;
namespace fs = std::filesystem;

namespace {

// A shot with every block and every shape, so each key of the table has a
// place to be read: sources box/sphere/mesh, emitters disc/box/mesh, forces
// acceleration/wind/vortex, an animated collider.
const char* kEverything = R"(frames: 1-6
fps: 24
output: out
domain:
  min: [0, 0, 0]
  max: [1, 1, 0.5]
  no_slip: [y-]
particle_spacing: 0.02
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0
    stiffness: 1000
    sources:
      - box: {min: [0.1, 0.1, 0.1], max: [0.3, 0.3, 0.3]}
      - sphere: {center: [0.6, 0.6, 0.25], radius: 0.1}
      - mesh: {file: cube.obj, transform: {scale: 0.2, translate: [0.7, 0.1, 0.1]}}
    emitters:
      - {shape: disc, center: [0.5, 0.9, 0.25], normal: [0, -1, 0], radius: 0.05, rate: 100, velocity: [0, -1, 0]}
      - {shape: box, box: {min: [0.1, 0.8, 0.1], max: [0.2, 0.9, 0.2]}, rate: 50}
      - {shape: mesh, mesh: cube.obj, transform: {scale: 0.1, translate: [0.8, 0.8, 0.2]}, rate: 50}
colliders:
  - name: paddle
    mesh: cube.obj
    transform: {scale: 0.1, translate: [0.4, 0.4, 0.2]}
    motion: {translate: [{frame: 1, value: [0, 0, 0]}, {frame: 6, value: [0.1, 0, 0]}]}
forces:
  - {type: acceleration, value: [0.5, 0, 0]}
  - {type: wind, velocity: [1, 0, 0], drag: 0.5, turbulence: {amplitude: 0.2, scale: 0.2}}
  - {type: vortex, center: [0.5, 0.5, 0.25], axis: [0, 1, 0], strength: 1, radius: 0.2}
)";

fs::path shotDir() {
    static const fs::path d = [] {
        const fs::path p = fs::temp_directory_path() / ("sphfx_keys_" + std::to_string(::getpid()));
        fs::create_directories(p);
        const std::string v = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n";
        const std::string f = "f 1 4 3\nf 1 3 2\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 8 7\nf 4 7 3\nf 1 5 8\n"
                              "f 1 8 4\nf 2 3 7\nf 2 7 6\n";
        std::ofstream(p / "cube.obj") << v << f;
        // same shape, other bytes: the examples' "paddle.obj"
        std::ofstream(p / "paddle.obj") << "# paddle\n" << v << f;
        std::ofstream(p / "shot.yaml") << kEverything;
        return p;
    }();
    return d;
}

Shot load(const std::vector<std::string>& sets = {}) { return loadShot(shotDir() / "shot.yaml", sets); }


std::string shotError(const std::string& yaml) {
    std::ofstream(shotDir() / "bad.yaml") << yaml;
    try {
        loadShot(shotDir() / "bad.yaml");
    } catch (const ShotError& e) {
        return e.what();
    }
    return "";
}

/// "fluids[0].emitters[1].rate" -> "fluids.0.emitters.1.rate" (--set syntax).
std::string setPath(const std::string& concrete) {
    return std::regex_replace(concrete, std::regex(R"(\[([0-9]+)\])"), ".$1");
}


std::string valueOf(const Shot& s, const std::string& path) {
    for (const auto& k : s.keys)
        if (k.path == path) return k.value;
    return "<not read>";
}

} // namespace

TEST(ShotKeys, EveryKeyOfTheTableIsReadAndEveryKeyReadIsInTheTable) {
    // Reading a key the table does not have is a programming error, thrown
    // by the accessor itself: loading this shot at all proves the second half.
    const Shot s = load();
    std::set<std::string> asked;
    for (const auto& p : s.keysAsked) asked.insert(KeyTable::patternOf(p));
    std::vector<std::string> neverRead;
    for (const auto& k : shotKeyTable().keys())
        if (!asked.count(k.path)) neverRead.push_back(k.path);
    EXPECT_TRUE(neverRead.empty()) << "in the table, never read: " << ::testing::PrintToString(neverRead);
    for (const auto& k : s.keys) {
        ASSERT_NE(k.spec, nullptr) << k.path;
        EXPECT_EQ(k.spec->kind, KeyKind::Value) << k.path;
    }
}

TEST(ShotKeys, AReaderAskingForAKeyOutsideItsTableIsAProgrammingError) {
    const KeyTable t({{"a", KeyKind::Value, "number", "", "1", Affects::Simulation, "2", ""}});
    YamlReader r("t.yaml", t);
    const YAML::Node n = YAML::Load("{a: 3}");
    EXPECT_EQ(r.number(n, "", "a", 1, 0, 10, false), 3);
    EXPECT_THROW(r.number(n, "", "b", 1, 0, 10, false), std::logic_error);
    EXPECT_THROW(KeyTable({{"x.y", KeyKind::Value, "", "", "", Affects::Nothing, "", ""}}), std::logic_error);
}

// For every key: a valid non-default value makes stale exactly the stages
// that depend on it. This is the test the missing solver.force_factor and
// solver.viscous_factor (not in the old hand-kept hash) would have failed.
TEST(ShotKeys, WalkingTheTableEveryKeyInvalidatesExactlyItsStages) {
    const Shot base = load();
    const uint64_t simBase = simParamsHash(base), surfBase = surfaceParamsHash(base), prevBase = previewParamsHash(base);
    int walked = 0;
    std::vector<std::string> noExample;
    for (const auto& k : shotKeyTable().keys()) {
        if (k.kind != KeyKind::Value) continue;
        if (k.example.empty()) {
            noExample.push_back(k.path);
            continue;
        }
        std::string at;
        for (const auto& p : base.keysAsked)
            if (KeyTable::patternOf(p) == k.path) {
                at = p;
                break;
            }
        ASSERT_FALSE(at.empty()) << k.path;
        const bool wholeItem = k.decidesBlock;
        const std::string target = wholeItem ? at.substr(0, at.rfind('.')) : at;
        // A method's own key: compared against the base with that method.
        const std::vector<std::string> prereq = k.needs.empty() ? std::vector<std::string>{}
                                                                : std::vector<std::string>{k.needs};
        const Shot with = prereq.empty() ? Shot{} : load(prereq);
        const Shot& ref = prereq.empty() ? base : with;
        const uint64_t simRef = prereq.empty() ? simBase : simParamsHash(with);
        const uint64_t surfRef = prereq.empty() ? surfBase : surfaceParamsHash(with);
        const uint64_t prevRef = prereq.empty() ? prevBase : previewParamsHash(with);
        Shot changed;
        try {
            std::vector<std::string> sets = prereq;
            sets.push_back(setPath(target) + "=" + k.example);
            changed = load(sets);
        } catch (const ShotError& e) {
            ADD_FAILURE() << k.path << ": the table's example is not valid here: " << e.what();
            continue;
        }
        if (!wholeItem) {
            EXPECT_NE(valueOf(changed, at), valueOf(ref, at)) << k.path << ": example equals the base value";
        }
        const bool simStale = simParamsHash(changed) != simRef, surfStale = surfaceParamsHash(changed) != surfRef;
        const bool prevStale = previewParamsHash(changed) != prevRef;
        const bool namesMoved = changed.particlePath(2) != ref.particlePath(2) ||
                                changed.meshPath(2) != ref.meshPath(2) || changed.volumePath(2) != ref.volumePath(2) ||
                                changed.previewPath(2) != ref.previewPath(2) ||
                                changed.pointsPath(2) != ref.pointsPath(2);
        switch (k.affects) {
        case Affects::Simulation:
            EXPECT_TRUE(simStale) << k.path << ": a simulation key left the caches valid";
            EXPECT_TRUE(surfStale) << k.path << ": a simulation key left the surfaces valid";
            break;
        case Affects::Surface:
            EXPECT_FALSE(simStale) << k.path << ": a surfacing key made the caches stale";
            EXPECT_TRUE(surfStale) << k.path << ": a surfacing key left the surfaces valid";
            EXPECT_TRUE(prevStale) << k.path << ": a surfacing key left the previews of the surfaces valid";
            break;
        case Affects::Preview:
            EXPECT_FALSE(simStale || surfStale) << k.path << ": a preview key made a cache or surface stale";
            EXPECT_TRUE(prevStale) << k.path << ": a preview key left the previews valid";
            break;
        case Affects::OutputNames:
            EXPECT_FALSE(simStale || surfStale || prevStale) << k.path;
            EXPECT_TRUE(namesMoved) << k.path << ": an output-name key moved no output";
            break;
        case Affects::Nothing:
            EXPECT_FALSE(simStale || surfStale || prevStale || namesMoved) << k.path;
            break;
        }
        ++walked;
    }
    EXPECT_EQ(noExample, std::vector<std::string>{});
    std::size_t values = 0;
    for (const auto& k : shotKeyTable().keys()) values += k.kind == KeyKind::Value;
    std::printf("key table: %zu keys (%zu values), %d walked, %zu without a second value\n",
                shotKeyTable().keys().size(), values, walked, noExample.size());
    EXPECT_EQ(std::size_t(walked) + noExample.size(), values);
}

TEST(ShotKeys, TheNamedSolverKeysInvalidateTheSimulation) {
    const Shot base = load();
    for (const char* set : {"solver.force_factor=0.1", "solver.viscous_factor=0.3"}) {
        const Shot s = load({set});
        EXPECT_NE(simParamsHash(s), simParamsHash(base)) << set;
    }
}

TEST(ShotKeys, FacesAndAxesAreRecordedByNameWhateverTheirOrder) {
    // `check` listed domain.open as "mask 51"; the list as the shot writes it,
    // in one order, so that the order given does not make the caches stale.
    const Shot a = load({"domain.open=[z+, x-]"}), b = load({"domain.open=[x-, z+]"});
    EXPECT_EQ(simParamsHash(a), simParamsHash(b));
    EXPECT_NE(simParamsHash(a), simParamsHash(load()));
    EXPECT_NE(a.keysText(Affects::Simulation).find("[x-, z+]"), std::string::npos) << a.keysText(Affects::Simulation);
    EXPECT_NE(load().keysText(Affects::Simulation).find("[y-]"), std::string::npos);  // no_slip
    const Shot p = load({"domain.periodic=[z, x]"});
    EXPECT_NE(p.keysText(Affects::Simulation).find("[x, z]"), std::string::npos) << p.keysText(Affects::Simulation);
    EXPECT_EQ(simParamsHash(p), simParamsHash(load({"domain.periodic=[x, z]"})));
    EXPECT_EQ(faceList(0), "[]");
    EXPECT_EQ(faceList(0x3f), "[x-, x+, y-, y+, z-, z+]");
    EXPECT_EQ(axisList(0x2), "[y]");
}

TEST(ShotKeys, AMeshKeyFollowsItsGeometryNotItsBytes) {
    // The key's value was the file's content hash: a re-export that changed
    // a comment or a timestamp made every cache stale (a re-simulation).
    // Now it is the hash of the geometry as imported: the same triangles in
    // other bytes (comments, normals, another face syntax) keep the caches,
    // a moved vertex does not.
    const fs::path d = shotDir() / "geometry";
    fs::create_directories(d);
    const std::string v = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n";
    const std::string f = "f 1 4 3\nf 1 3 2\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 8 7\nf 4 7 3\nf 1 5 8\n"
                          "f 1 8 4\nf 2 3 7\nf 2 7 6\n";
    std::string shot = kEverything;
    shot = std::regex_replace(shot, std::regex("mesh: cube\\.obj"), "mesh: blade.obj");
    std::ofstream(d / "shot.yaml") << shot;
    std::ofstream(d / "cube.obj") << v << f;  // the fill's
    auto hashWith = [&](const std::string& obj) {
        std::ofstream(d / "blade.obj", std::ios::trunc) << obj;
        const Shot s = loadShot(d / "shot.yaml");
        EXPECT_NE(valueOf(s, "colliders[0].mesh").find("blade.obj (geometry xxh64 "), std::string::npos)
            << valueOf(s, "colliders[0].mesh");
        return simParamsHash(s);
    };
    const uint64_t base = hashWith(v + f);
    EXPECT_EQ(hashWith("# exported 2026-12-25 10:31:07 by a DCC\n" + v + f), base);
    std::string withNormals = v + "vn 0 0 1\n";
    for (const char* face : {"1 4 3", "1 3 2", "5 6 7", "5 7 8", "1 2 6", "1 6 5", "4 8 7", "4 7 3", "1 5 8", "1 8 4",
                             "2 3 7", "2 7 6"}) {
        std::istringstream in(face);
        int a, b, c;
        in >> a >> b >> c;
        withNormals += fmt::format("f {}//1 {}//1 {}//1\n", a, b, c);
    }
    EXPECT_EQ(hashWith(withNormals), base) << "normals given with the faces";
    std::string moved = v;
    moved.replace(moved.find("v 1 1 1"), 7, "v 1 1 1.1");
    EXPECT_NE(hashWith(moved + f), base) << "a moved vertex left the caches valid";
    fs::remove_all(d);
}

TEST(ShotKeys, TheRangeIsNotTheTrajectory) {
    const Shot base = load();
    EXPECT_EQ(simParamsHash(load({"frames=1-40"})), simParamsHash(base));
    EXPECT_EQ(simParamsHash(load({"frames=1-3"})), simParamsHash(base));
    EXPECT_EQ(simParamsHash(load({"frames=1-40x2"})), simParamsHash(base));
    EXPECT_NE(simParamsHash(load({"frames=2-40"})), simParamsHash(base));
    EXPECT_NE(simParamsHash(load({"fps=25"})), simParamsHash(base));
}

TEST(ShotKeys, AKeyNobodyReadsIsAnErrorInEveryBlock) {
    auto with = [](const std::string& from, const std::string& to) {
        std::string s = kEverything;
        const auto at = s.find(from);
        EXPECT_NE(at, std::string::npos) << from;
        return s.replace(at, from.size(), to);
    };
    const std::string boxRadius = shotError(with("{shape: box, box:", "{shape: box, radius: 0.1, box:"));
    EXPECT_NE(boxRadius.find("bad.yaml:20:22: fluids[0].emitters[1].radius: not used by shape 'box'"), std::string::npos)
        << boxRadius;
    EXPECT_NE(shotError(with("{shape: disc,", "{shape: disc, transform: {scale: 2},"))
                  .find("fluids[0].emitters[0].transform: not used by shape 'disc'"),
              std::string::npos);
    EXPECT_NE(shotError(with("{shape: box, box:", "{shape: box, mesh: cube.obj, box:"))
                  .find("fluids[0].emitters[1].mesh: not used by shape 'box'"),
              std::string::npos);
    EXPECT_NE(shotError(with("{type: wind,", "{type: wind, radius: 1,")).find("forces[1].radius: not used by type 'wind'"),
              std::string::npos);
    EXPECT_NE(shotError(with("{type: acceleration,", "{type: acceleration, drag: 1,"))
                  .find("forces[0].drag: not used by type 'acceleration'"),
              std::string::npos);
    EXPECT_NE(shotError(with("strength: 1, radius: 0.2}", "strength: 1, radius: 0.2, turbulence: {amplitude: 1, scale: 1}}"))
                  .find("forces[2].turbulence: not used by type 'vortex'"),
              std::string::npos);
    // unknown keys name what the block has
    const std::string sphere = shotError(with("radius: 0.1}", "radius: 0.1, file: a.obj}"));
    EXPECT_NE(sphere.find("fluids[0].sources[1].sphere.file: unknown key (expected one of: center, radius)"),
              std::string::npos)
        << sphere;
    const struct {
        const char* from;
        const char* to;
        const char* key;
    } unknown[] = {
        {"  no_slip: [y-]\n", "  no_slip: [y-]\n  flor: 0\n", "domain.flor: unknown key"},
        {"fps: 24\n", "fps: 24\nsolver: {cfll: 1}\n", "solver.cfll: unknown key"},
        {"    stiffness: 1000\n", "    stiffness: 1000\n    colour: blue\n", "fluids[0].colour: unknown key"},
        {"  - name: paddle\n", "  - name: paddle\n    bounce: 1\n", "colliders[0].bounce: unknown key"},
        {"motion: {translate:", "motion: {spin: 1, translate:", "colliders[0].motion.spin: unknown key"},
        {"{scale: 0.1, translate: [0.4", "{scale: 0.1, shear: 1, translate: [0.4", "colliders[0].transform.shear: unknown key"},
        {"turbulence: {amplitude: 0.2,", "turbulence: {speed: 1, amplitude: 0.2,", "forces[1].turbulence.speed: unknown key"},
        {"fps: 24\n", "fps: 24\nsurface: {voxels: 1}\n", "surface.voxels: unknown key"},
        {"fps: 24\n", "fps: 24\noutputs: {mesh_file: a}\n", "outputs.mesh_file: unknown key"},
        {"[{frame: 1, value:", "[{frame: 1, ease: in, value:", "colliders[0].motion.translate[0].ease: unknown key"},
    };
    for (const auto& u : unknown) {
        const std::string e = shotError(with(u.from, u.to));
        EXPECT_NE(e.find(u.key), std::string::npos) << u.key << " -> " << e;
    }
}

// The issue's rule: keys of one solver method are errors under the other,
// named by file, line and key; stiffness is not required under dfsph.
TEST(ShotKeys, AMethodsOwnKeysAreErrorsUnderTheOtherMethod) {
    auto in = [](std::string s, const std::string& from, const std::string& to) {
        const auto at = s.find(from);
        EXPECT_NE(at, std::string::npos) << from;
        return s.replace(at, from.size(), to);
    };
    auto with = [&](const std::string& from, const std::string& to) { return in(kEverything, from, to); };
    const std::string stiff = shotError(with("fps: 24\n", "fps: 24\nsolver: {method: dfsph}\n"));
    EXPECT_NE(stiff.find("bad.yaml:14:16: fluids[0].stiffness: applies only to solver.method: wcsph (the shot's "
                         "solver.method is dfsph)"),
              std::string::npos)
        << stiff;
    const std::string maxErr = shotError(with("fps: 24\n", "fps: 24\nsolver: {max_density_error: 0.001}\n"));
    EXPECT_NE(maxErr.find("bad.yaml:3:29: solver.max_density_error: applies only to solver.method: dfsph (the shot's "
                          "solver.method is wcsph)"),
              std::string::npos)
        << maxErr;
    const std::string av =
        shotError(with("fps: 24\n", "fps: 24\nsolver: {method: dfsph, artificial_viscosity: 0.1}\n"));
    EXPECT_NE(av.find("solver.artificial_viscosity: applies only to solver.method: wcsph"), std::string::npos) << av;
    // without stiffness a dfsph shot loads, a wcsph one names the missing key
    const std::string noStiffness = with("    stiffness: 1000\n", "");
    EXPECT_EQ(shotError(in(noStiffness, "fps: 24\n", "fps: 24\nsolver: {method: dfsph, max_dt: 0.002}\n")), "");
    EXPECT_NE(shotError(noStiffness).find("fluids[0].stiffness: missing required key"), std::string::npos);
    const Shot d = load({"solver.method=dfsph", "solver.max_dt=0.002", "solver.max_density_iterations=1"});
    EXPECT_EQ(d.sim.solver.method, "dfsph");
    EXPECT_EQ(d.sim.solver.maxDt, 0.002);
    EXPECT_EQ(d.sim.solver.cfl, 0.1);  // dfsph's default
    EXPECT_EQ(d.sim.solver.maxDensityIterations, 1);
    EXPECT_EQ(d.sim.solver.minDensityIterations, 1);  // the default 2 follows the maximum down
    EXPECT_EQ(load().sim.solver.cfl, 0.4);
    // --set solver.method=dfsph on this WCSPH shot drops its stiffness, saying so
    EXPECT_EQ(d.warnings.size(), load().warnings.size() + 1);
    EXPECT_NE(d.warnings.at(0).find("shot.yaml: fluids[0].stiffness (line 13) is not used: it applies only to "
                                    "solver.method=wcsph (--set solver.method=dfsph)"),
              std::string::npos)
        << d.warnings.at(0);
    // given with --set too, it stays an error
    EXPECT_THROW(load({"solver.method=dfsph", "fluids.water.stiffness=500"}), ShotError);
    try {
        load({"solver.method=dfsph", "solver.max_density_iterations=3", "solver.min_density_iterations=4"});
        ADD_FAILURE() << "a minimum above the maximum was accepted";
    } catch (const ShotError& e) {
        EXPECT_NE(std::string(e.what()).find("solver.min_density_iterations: out of range (got 4, expected in [0, 3])"),
                  std::string::npos)
            << e.what();
    }
}

TEST(ShotKeys, TheReadmeTableIsTheKeyTable) {
    std::ifstream in(fs::path(SPHFX_SOURCE_DIR) / "README.md");
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string readme = ss.str();
    const std::string begin = "<!-- shot-keys:begin (sphfx keys --markdown) -->\n", end = "<!-- shot-keys:end -->";
    const auto a = readme.find(begin), b = readme.find(end);
    ASSERT_NE(a, std::string::npos);
    ASSERT_NE(b, std::string::npos);
    EXPECT_EQ(readme.substr(a + begin.size(), b - a - begin.size()), keyTableMarkdown(shotKeyTable()))
        << "regenerate the README's table with: build/sphfx keys --markdown";
}
