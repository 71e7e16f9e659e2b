// Shot validation: every bad input names file:line:col and the key.
#include "errors.h"
#include "shot.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

using namespace sphfx;

namespace {
const char* kGood = R"(frames: 1-48
fps: 24
output: out/test
domain:
  min: [0, 0, 0]
  max: [1, 1, 0.5]
gravity: [0, -9.81, 0]
particle_spacing: 0.02
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 400
    sources:
      - box: {min: [0, 0, 0], max: [0.2, 0.4, 0.5]}
solver:
  cfl: 0.4
  max_substeps: 500
outputs:
  particles: cache/p.$F4.vdb
)";

std::string replaced(const std::string& from, const std::string& to) {
    std::string s = kGood;
    const auto at = s.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return s.replace(at, from.size(), to);
}

std::string errorOf(const std::string& yaml, const std::vector<std::string>& sets = {}) {
    try {
        loadShotFromString(yaml, "shot.yaml", "/tmp", sets);
    } catch (const ShotError& e) {
        return e.what();
    }
    return "";
}
} // namespace

// WCSPH with a sound speed under 5x the speed of a fall to the floor is
// warned about (not refused), naming the key's line: it would compress by
// about (v / c)^2. Boxes, spheres and emitters count; no gravity, no fall.
TEST(Shot, ASoftStiffnessIsWarnedAboutWithTheCompressionItGives) {
    auto warningsOf = [](const std::string& yaml) {
        std::string all;
        for (const auto& w : loadShotFromString(yaml, "shot.yaml", "/tmp").warnings)
            if (w.find("stiffness: sound speed") != std::string::npos) all += w + "\n";
        return all;
    };
    EXPECT_EQ(warningsOf(kGood), "") << "c = 20 m/s against a 2.8 m/s fall from 0.4 m";
    const std::string soft = warningsOf(replaced("stiffness: 400", "stiffness: 4"));
    EXPECT_NE(soft.find("shot.yaml:13:16: fluids[0].stiffness: sound speed sqrt(4) = 2 m/s is under 5x the 2.8 m/s "
                        "fluid 'water' reaches falling to the floor: WCSPH will compress it by about (v/c)^2 = 2e+02 %"),
              std::string::npos)
        << soft;
    // a ball of water high up: 0.95 m of fall, 4.3 m/s, 5x of it above c = 20
    const std::string ball = warningsOf(replaced("box: {min: [0, 0, 0], max: [0.2, 0.4, 0.5]}",
                                                 "sphere: {center: [0.5, 0.9, 0.25], radius: 0.05}"));
    EXPECT_NE(ball.find("is under 5x the 4.32 m/s"), std::string::npos) << ball;
    std::string weightless = replaced("stiffness: 400", "stiffness: 4");
    weightless.replace(weightless.find("gravity: [0, -9.81, 0]"), 22, "gravity: [0, 0, 0]");
    EXPECT_EQ(warningsOf(weightless), "") << "no gravity: nothing falls";
}

TEST(Shot, ParsesAGoodShot) {
    const Shot s = loadShotFromString(kGood, "shot.yaml", "/base");
    EXPECT_EQ(s.frames.size(), 48u);
    EXPECT_EQ(s.firstFrame(), 1);
    EXPECT_DOUBLE_EQ(s.frameTime(25), 1.0);
    EXPECT_EQ(s.outputDir, std::filesystem::path("/base/out/test"));
    EXPECT_EQ(s.particlePath(7), std::filesystem::path("/base/out/test/cache/p.0007.vdb"));
    ASSERT_EQ(s.sim.fluids.size(), 1u);
    EXPECT_EQ(s.sim.fluids[0].name, "water");
    EXPECT_FLOAT_EQ(s.sim.fluids[0].stiffness, 400.f);
    ASSERT_EQ(s.sim.fluids[0].boxSources.size(), 1u);
    EXPECT_FLOAT_EQ(s.sim.fluids[0].boxSources[0].max[1], 0.4f);
    EXPECT_EQ(s.sim.solver.maxSubsteps, 500);
    EXPECT_FLOAT_EQ(s.sim.kernelRadius(), 0.04f);
}

TEST(Shot, UnknownKeyNamesLineColumnAndKey) {
    const std::string e = errorOf(replaced("  cfl: 0.4", "  cfll: 0.4"));
    EXPECT_NE(e.find("shot.yaml:17:3: solver.cfll: unknown key"), std::string::npos) << e;
    EXPECT_NE(e.find("cfl"), std::string::npos) << e;
}

// yaml-cpp keeps both entries of a key given twice and a look-up finds the
// first: `fps: 30` added under `fps: 24` was silently ignored (a second
// `solver:` block dropped its method). Refused at the second, naming the first.
TEST(Shot, AKeyGivenTwiceInOneMapIsAnErrorNamingBothLines) {
    const std::string top = errorOf(replaced("fps: 24\n", "fps: 24\nfps: 30\n"));
    EXPECT_NE(top.find("shot.yaml:3:1: fps: duplicate key (first given at line 2"), std::string::npos) << top;
    const std::string nested = errorOf(replaced("    viscosity: 0.001\n", "    viscosity: 0.001\n    viscosity: 0.1\n"));
    EXPECT_NE(nested.find("shot.yaml:13:5: fluids[0].viscosity: duplicate key (first given at line 12"),
              std::string::npos)
        << nested;
    const std::string block = errorOf(std::string(kGood) + "solver: {cfl: 0.2}\n");
    EXPECT_NE(block.find("shot.yaml:21:1: solver: duplicate key (first given at line 16"), std::string::npos) << block;
    // the same key in two maps is not a duplicate
    EXPECT_EQ(errorOf(replaced("particles: cache/p.$F4.vdb", "particles: cache/p.$F4.vdb\n  mesh: m.$F4.obj")), "");
}

TEST(Shot, WrongTypeSaysWhatWasGotAndExpected) {
    const std::string e = errorOf(replaced("particle_spacing: 0.02", "particle_spacing: fine"));
    EXPECT_NE(e.find("shot.yaml:8:19: particle_spacing: wrong type (got 'fine', expected a number)"), std::string::npos)
        << e;
    const std::string e2 = errorOf(replaced("gravity: [0, -9.81, 0]", "gravity: [0, -9.81]"));
    EXPECT_NE(e2.find("shot.yaml:7:10: gravity: wrong type (got a list of 2, expected a list of 3"), std::string::npos)
        << e2;
}

TEST(Shot, OutOfRangeValuesAreRejectedNotClamped) {
    EXPECT_NE(errorOf(replaced("rest_density: 1000", "rest_density: -1000"))
                  .find("shot.yaml:11:19: fluids[0].rest_density: out of range (got -1000, expected > 0)"),
              std::string::npos);
    EXPECT_NE(errorOf(replaced("particle_spacing: 0.02", "particle_spacing: 0"))
                  .find("particle_spacing: out of range (got 0, expected > 0)"),
              std::string::npos);
    EXPECT_NE(errorOf(replaced("  cfl: 0.4", "  cfl: 3")).find("solver.cfl: out of range (got 3, expected in (0, 1])"),
              std::string::npos);
    EXPECT_NE(errorOf(replaced("viscosity: 0.001", "viscosity: -1")).find("fluids[0].viscosity: out of range"),
              std::string::npos);
    EXPECT_NE(errorOf(replaced("max_substeps: 500", "max_substeps: 0")).find("solver.max_substeps: out of range"),
              std::string::npos);
    // surface.offset is bounded by the kernel radius (2 s = 0.04 m here), printed as the user wrote it
    const std::string off = errorOf(kGood, {"surface.offset=-0.5"});
    EXPECT_NE(off.find("surface.offset: out of range (got -0.5, expected in [-0.16, 0.16])"), std::string::npos) << off;
    const Shot ok = loadShotFromString(kGood, "shot.yaml", "/base", {"surface.offset=-0.01", "surface.preserve_volume=false"});
    EXPECT_FLOAT_EQ(ok.surface.offset, -0.01f);
    EXPECT_FALSE(ok.surface.preserveVolume);
    EXPECT_TRUE(loadShotFromString(kGood, "shot.yaml", "/base").surface.preserveVolume);
}

TEST(Shot, AnisotropyKeysBelongToTheAnisotropicMethod) {
    const Shot m = loadShotFromString(kGood, "shot.yaml", "/base");
    EXPECT_FALSE(m.surface.anisotropic);
    // a key of the other method is an error, not silently ignored
    const std::string e = errorOf(kGood, {"surface.anisotropy_max_stretch=3"});
    EXPECT_NE(e.find("surface.anisotropy_max_stretch: applies only to surface.method: anisotropic"), std::string::npos)
        << e;
    const Shot a = loadShotFromString(kGood, "shot.yaml", "/base",
                                      {"surface.method=anisotropic", "surface.anisotropy_max_stretch=3"});
    EXPECT_TRUE(a.surface.anisotropic);
    EXPECT_FLOAT_EQ(a.surface.anisotropyMaxStretch, 3.f);
    EXPECT_FLOAT_EQ(a.surface.anisotropySmoothing, 0.f);
    EXPECT_EQ(a.surface.anisotropyMinNeighbours, 6);
    // the paper's smoothing pulls a flat face's kernels in past any iso: refused up front
    const std::string s9 = errorOf(kGood, {"surface.method=anisotropic", "surface.anisotropy_smoothing=0.9"});
    EXPECT_NE(s9.find("surface.anisotropy_smoothing: 0.9 with anisotropy_max_stretch 4 leaves a flat face with no field"),
              std::string::npos)
        << s9;
    // ... unless the user gives the iso
    EXPECT_NO_THROW(loadShotFromString(kGood, "shot.yaml", "/base",
                                       {"surface.method=anisotropic", "surface.anisotropy_smoothing=0.9", "surface.iso=0.05"}));
    EXPECT_NE(errorOf(kGood, {"surface.method=ellipsoid"}).find("surface.method"), std::string::npos);
}

TEST(Shot, EmptyOrBadFrameRange) {
    EXPECT_NE(errorOf(replaced("frames: 1-48", "frames: 48-1")).find("shot.yaml:1:9: frames:"), std::string::npos);
    EXPECT_NE(errorOf(replaced("frames: 1-48", "frames: ''")).find("frames: empty frame range"), std::string::npos);
}

TEST(Shot, MissingRequiredKeys) {
    EXPECT_NE(errorOf(replaced("particle_spacing: 0.02\n", "")).find("particle_spacing: missing required key"),
              std::string::npos);
    EXPECT_NE(errorOf(replaced("    stiffness: 400\n", "")).find("fluids[0].stiffness: missing required key"),
              std::string::npos);
}

TEST(Shot, GeometryIsChecked) {
    EXPECT_NE(errorOf(replaced("max: [1, 1, 0.5]", "max: [1, 0, 0.5]")).find("domain.max: box is empty along y"),
              std::string::npos);
    EXPECT_NE(errorOf(replaced("max: [0.2, 0.4, 0.5]", "max: [0.2, 1.4, 0.5]"))
                  .find("fluids[0].sources[0].box: box reaches outside the domain along y"),
              std::string::npos);
    EXPECT_NE(errorOf(replaced("cache/p.$F4.vdb", "cache/p.vdb")).find("outputs.particles: pattern has no frame token"),
              std::string::npos);
}

TEST(Shot, SetOverridesWithTheSameValidation) {
    const Shot s = loadShotFromString(kGood, "shot.yaml", "/base",
                                      {"particle_spacing=0.01", "fluids.water.viscosity=0.5", "fluids.0.stiffness=900",
                                       "solver.kernel_ratio=2.5", "gravity=[0,0,-9.81]"});
    EXPECT_FLOAT_EQ(s.sim.particleSpacing, 0.01f);
    EXPECT_FLOAT_EQ(s.sim.fluids[0].viscosity, 0.5f);
    EXPECT_FLOAT_EQ(s.sim.fluids[0].stiffness, 900.f);
    EXPECT_FLOAT_EQ(s.sim.solver.kernelRatio, 2.5f);
    EXPECT_FLOAT_EQ(s.sim.gravity[2], -9.81f);
    const std::string e = errorOf(kGood, {"particle_spacing=-1"});
    EXPECT_NE(e.find("shot.yaml (--set particle_spacing=-1): particle_spacing: out of range"), std::string::npos) << e;
    EXPECT_NE(errorOf(kGood, {"solver.cfll=0.3"}).find("solver.cfll: unknown key"), std::string::npos);
    EXPECT_NE(errorOf(kGood, {"fluids.oil.viscosity=1"}).find("no list item 'oil' (the list has 1 item(s), named 'water'"),
              std::string::npos) << errorOf(kGood, {"fluids.oil.viscosity=1"});
    EXPECT_NE(errorOf(kGood, {"nonsense"}).find("expected key.path=value"), std::string::npos);
}

// The key paths messages and `check` print, fluids[0].viscosity, work in
// --set too: `fluids[0].emitters[0].rate=…` made a key "emitters[0]" and
// failed as "fluids[0].emitters[0]: unknown key".
TEST(Shot, SetTakesTheKeyPathsMessagesPrint) {
    const Shot s = loadShotFromString(kGood, "shot.yaml", "/base",
                                      {"fluids[0].viscosity=0.5", "fluids[water].stiffness=900",
                                       "fluids[0].sources[0].box.max=[0.2,0.3,0.5]"});
    EXPECT_FLOAT_EQ(s.sim.fluids[0].viscosity, 0.5f);
    EXPECT_FLOAT_EQ(s.sim.fluids[0].stiffness, 900.f);
    EXPECT_FLOAT_EQ(s.sim.fluids[0].boxSources[0].max[1], 0.3f);
    EXPECT_NE(errorOf(kGood, {"fluids[1].viscosity=1"}).find("fluids: no list item '1' (the list has 1 item(s), named 'water': give a name or an index from 0)"),
              std::string::npos);
    EXPECT_NE(errorOf(kGood, {"fluids[0.viscosity=1"}).find("'[' without ']' in key path"), std::string::npos);
    EXPECT_NE(errorOf(kGood, {"fluids[0]viscosity=1"}).find("text after ']'"), std::string::npos);
    EXPECT_NE(errorOf(kGood, {"fluids[].viscosity=1"}).find("empty '[]'"), std::string::npos);
}

TEST(Shot, SeveralFluidsAreSurfacedAsPartsNamedBeforeTheFrameNumber) {
    const Shot one = loadShotFromString(kGood, "shot.yaml", "/base");
    EXPECT_EQ(one.surfaceParts(), std::vector<std::string>{""});
    EXPECT_EQ(one.meshPath(7), std::filesystem::path("/base/out/test/surface/surface.0007.obj"));
    const std::string oil = "  - name: oil\n    rest_density: 800\n    viscosity: 0.05\n    stiffness: 400\n"
                            "    sources:\n      - box: {min: [0.5, 0, 0], max: [0.7, 0.4, 0.5]}\n";
    const std::string two = replaced("solver:\n", oil + "solver:\n");
    const Shot s = loadShotFromString(two, "shot.yaml", "/base", {"outputs.volume=vol/####.vdb"});
    EXPECT_EQ(s.surfaceParts(), (std::vector<std::string>{"water", "oil"}));
    EXPECT_EQ(s.meshPath(7, "oil"), std::filesystem::path("/base/out/test/surface/surface.oil.0007.obj"));
    EXPECT_EQ(s.volumePath(12, "water"), std::filesystem::path("/base/out/test/vol/water.0012.vdb"));
    // the frame token in a folder's name: the fluid before the extension
    const Shot folders = loadShotFromString(two, "shot.yaml", "/base", {"outputs.mesh=$F4/surface.obj"});
    EXPECT_EQ(folders.meshPath(3, "oil"), std::filesystem::path("/base/out/test/0003/surface.oil.obj"));
    const Shot together = loadShotFromString(two, "shot.yaml", "/base", {"surface.separate_fluids=false"});
    EXPECT_EQ(together.surfaceParts(), std::vector<std::string>{""});
    // the names go into file names
    std::string spaced = two;
    spaced.replace(spaced.find("name: oil"), 9, "name: 'light oil'");
    const std::string e = errorOf(spaced);
    EXPECT_NE(e.find("fluids[1].name: 'light oil' goes into the surface files' names"), std::string::npos) << e;
    EXPECT_EQ(errorOf(spaced, {"surface.separate_fluids=false"}), "");
}

TEST(Shot, MissingFileAndSyntaxError) {
    try {
        loadShot("/nonexistent/shot.yaml");
        FAIL();
    } catch (const ShotError& e) {
        EXPECT_NE(std::string(e.what()).find("/nonexistent/shot.yaml: cannot open shot file"), std::string::npos);
    }
    EXPECT_NE(errorOf("frames: [1, 2\nfps: 3").find("shot.yaml:"), std::string::npos);
    EXPECT_NE(errorOf("").find("the shot file is empty"), std::string::npos);
}

TEST(Shot, ShippedConfigsValidate) {
    for (const auto& entry : std::filesystem::directory_iterator(SPHFX_CONFIGS_DIR))
        if (entry.path().extension() == ".yaml") {
            EXPECT_NO_THROW(loadShot(entry.path())) << entry.path();
        }
}

namespace {
// A shot folder with meshes: a closed cube, an open one, a degenerate one.
std::filesystem::path sceneDir() {
    const auto d = std::filesystem::temp_directory_path() / ("sphfx_shot_scene_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    const std::string v = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n";
    const std::string f = "f 1 4 3\nf 1 3 2\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 8 7\nf 4 7 3\nf 1 5 8\nf 1 8 4\n";
    std::ofstream(d / "open.obj") << v << f;
    std::ofstream(d / "cube.obj") << v << f << "f 2 3 7\nf 2 7 6\n";
    std::ofstream(d / "degenerate.obj") << v << f << "f 2 3 7\nf 2 7 6\nf 1 1 2\n";
    std::ofstream(d / "garbage.stl") << std::string("\x01\x02\x03 definitely not a mesh \xff", 28);
    return d;
}
std::string sceneShot(const std::string& extra, const std::string& sources = "") {
    std::string s = kGood;
    // c = 31.6 m/s: over 5x the 4.4 m/s of the emitters' fall from 0.9 m at
    // 1 m/s (a softer water is warned about: Shot.ASoftStiffness...)
    s.replace(s.find("stiffness: 400"), 14, "stiffness: 1000");
    const std::string at = "      - box: {min: [0, 0, 0], max: [0.2, 0.4, 0.5]}\n";
    s.replace(s.find(at), at.size(), at + sources);
    return s + extra;
}
std::string sceneError(const std::string& yaml) {
    try {
        loadShotFromString(yaml, "shot.yaml", sceneDir());
    } catch (const ShotError& e) {
        return e.what();
    }
    return "";
}
} // namespace

TEST(ShotScene, AnEmitterOutsideTheFramesIsWarnedAboutNamingItsLine) {
    // start_frame 80 in a shot of frames 1-48 said only "the shot has no
    // particles" (with a box source, nothing at all).
    auto emitterWarnings = [](const std::string& keys) {
        std::string all;
        const std::string yaml = sceneShot("", R"(    emitters:
      - {shape: disc, center: [0.5, 0.9, 0.25], normal: [0, -1, 0], radius: 0.05, rate: 100,
         velocity: [0, -1, 0], )" + keys + "}\n");
        for (const auto& w : loadShotFromString(yaml, "shot.yaml", sceneDir()).warnings)
            if (w.find("the emitter adds no particle") != std::string::npos) all += w + "\n";
        return all;
    };
    EXPECT_EQ(emitterWarnings("start_frame: 5, end_frame: 29"), "");
    EXPECT_EQ(emitterWarnings("start_frame: 47"), "");  // emits from frame 47 on: frame 48 has it
    const std::string late = emitterWarnings("start_frame: 80");
    EXPECT_NE(late.find("shot.yaml:18:"), std::string::npos) << late;  // the key's own line
    EXPECT_NE(late.find("fluids[0].emitters[0].start_frame: 80 is not before the last frame (48 of frames 1-48)"),
              std::string::npos) << late;
    EXPECT_NE(emitterWarnings("start_frame: 48").find("start_frame: 48"), std::string::npos);
    const std::string early = emitterWarnings("start_frame: -10, end_frame: 1");
    EXPECT_NE(early.find("fluids[0].emitters[0].end_frame: 1 is not after the first frame (1 of frames 1-48)"),
              std::string::npos) << early;
}

TEST(ShotScene, CollidersSourcesEmittersAndForcesParse) {
    const std::string yaml = sceneShot(R"(domain_unused: 0
)", "");
    EXPECT_NE(sceneError(yaml).find("domain_unused: unknown key"), std::string::npos);
    const Shot s = loadShotFromString(sceneShot(R"(colliders:
  - name: paddle
    mesh: cube.obj
    transform: {scale: 0.1, translate: [0.5, 0.2, 0.2]}
    motion:
      pivot: [0.55, 0.25, 0.25]
      rotate: [{frame: 1, value: [0, 0, 0]}, {frame: 25, value: [0, 90, 0]}]
    friction: 0.3
forces:
  - {type: acceleration, value: [{frame: 1, value: [0, 0, 0]}, {frame: 49, value: [1, 0, 0]}]}
  - {type: wind, velocity: [2, 0, 0], drag: 0.5, turbulence: {amplitude: 0.3, scale: 0.2}}
  - {type: vortex, center: [0.5, 0, 0.25], axis: [0, 2, 0], strength: 1.5, radius: 0.2}
)", R"(      - sphere: {center: [0.6, 0.6, 0.25], radius: 0.1}
      - mesh: {file: cube.obj, transform: {scale: 0.2, translate: [0.7, 0.1, 0.1]}, level: 0.5}
    emitters:
      - {shape: disc, center: [0.5, 0.9, 0.25], normal: [0, -1, 0], radius: 0.05, rate: 500,
         velocity: [0, -1, 0], lifetime: 1.5, start_frame: 5, end_frame: 29, seed: 3}
)"), "shot.yaml", sceneDir());
    ASSERT_EQ(s.sim.scene.colliders.size(), 1u);
    const auto& c = s.sim.scene.colliders[0];
    EXPECT_EQ(c.name, "paddle");
    EXPECT_TRUE(c.motion.animated());
    EXPECT_DOUBLE_EQ(c.motion.rotateDegrees.times[1], 1.0);  // frame 25 at 24 fps, first frame 1
    EXPECT_FLOAT_EQ(c.friction, 0.3f);
    EXPECT_NEAR(c.shape->bounds().max[0], 0.6f, 1e-6);
    ASSERT_EQ(s.sim.fluids[0].fills.size(), 2u);
    EXPECT_NEAR(s.sim.fluids[0].fills[1].levelY, 0.2f, 1e-6);  // half of [0.1, 0.3]
    EXPECT_NEAR(s.sim.fluids[0].fills[1].volume, 0.004, 1e-6);
    ASSERT_EQ(s.sim.scene.emitters.size(), 1u);
    const auto& e = s.sim.scene.emitters[0];
    EXPECT_DOUBLE_EQ(e.startSeconds, 4.0 / 24);
    EXPECT_DOUBLE_EQ(e.endSeconds, 28.0 / 24);
    EXPECT_EQ(e.seed, 3u);
    ASSERT_EQ(s.sim.scene.forces.size(), 3u);
    EXPECT_NEAR(s.sim.scene.forces[2].axis[1], 1.f, 1e-6);  // normalised
    EXPECT_EQ(s.meshes.size(), 2u);
    EXPECT_TRUE(s.warnings.empty());
    // A scene key's value changes with the scene (so the params hash does).
    const Shot t = loadShotFromString(sceneShot("colliders:\n  - {mesh: cube.obj, friction: 0.2}\n"), "shot.yaml", sceneDir());
    const Shot u = loadShotFromString(sceneShot("colliders:\n  - {mesh: cube.obj, friction: 0.3}\n"), "shot.yaml", sceneDir());
    EXPECT_NE(t.keysText(Affects::Simulation), u.keysText(Affects::Simulation));
}

TEST(ShotScene, BadGeometryNamesTheShotLineTheKeyAndTheFile) {
    auto err = [](const std::string& extra, const std::string& sources = "") { return sceneError(sceneShot(extra, sources)); };
    const std::string missing = err("colliders:\n  - mesh: nothere.obj\n");
    EXPECT_NE(missing.find("shot.yaml:22:11: "), std::string::npos) << missing;
    EXPECT_NE(missing.find("colliders[0].mesh: "), std::string::npos) << missing;
    EXPECT_NE(missing.find("nothere.obj: cannot open mesh file"), std::string::npos) << missing;
    const std::string garbage = err("colliders:\n  - mesh: garbage.stl\n");
    EXPECT_NE(garbage.find("garbage.stl: the mesh importer (assimp) cannot read it"), std::string::npos) << garbage;
    const std::string open = err("", "      - mesh: {file: open.obj}\n");
    EXPECT_NE(open.find("fluids[0].sources[1].mesh.file: open.obj: the mesh is not closed (4 boundary edge(s)"),
              std::string::npos)
        << open;
    EXPECT_NE(open.find("winding_number: true"), std::string::npos);
    // the explicit winding-number fill takes the open mesh
    const Shot w = loadShotFromString(sceneShot("", "      - mesh: {file: open.obj, winding_number: true}\n"), "shot.yaml", sceneDir());
    EXPECT_EQ(w.sim.fluids[0].fills.size(), 1u);
    // an open collider and dropped degenerate triangles are warnings, with the line
    const Shot d = loadShotFromString(sceneShot("colliders:\n  - mesh: open.obj\n  - mesh: degenerate.obj\n"), "shot.yaml", sceneDir());
    ASSERT_EQ(d.warnings.size(), 2u);
    EXPECT_NE(d.warnings[0].find("shot.yaml:22:11: "), std::string::npos) << d.warnings[0];
    EXPECT_NE(d.warnings[0].find("not closed (4 boundary edge(s)"), std::string::npos) << d.warnings[0];
    EXPECT_NE(d.warnings[1].find("dropped 1 zero-area triangle(s)"), std::string::npos) << d.warnings[1];
    EXPECT_NE(err("forces:\n  - {type: gust}\n").find("forces[0].type: unknown force (got 'gust'"), std::string::npos);
    EXPECT_NE(err("forces:\n  - {type: acceleration, value: [{frame: 5, value: [0,0,0]}, {frame: 2, value: [1,0,0]}]}\n")
                  .find("keyframes must have increasing frames"),
              std::string::npos);
    EXPECT_NE(err("", "    emitters:\n      - {shape: cone, rate: 1}\n").find("unknown emitter shape (got 'cone'"),
              std::string::npos);
    EXPECT_NE(err("", "    emitters:\n      - {shape: disc, center: [0,0,0], radius: 0.1}\n").find("rate: missing required key"),
              std::string::npos);
    EXPECT_NE(err("colliders:\n  - {mesh: cube.obj, transform: {scale: 0}}\n").find("zero scale"), std::string::npos);
}

TEST(ShotScene, PeriodicAndNoSlipWalls) {
    auto withDomain = [](const std::string& extra) {
        return replaced("  max: [1, 1, 0.5]\n", "  max: [1, 1, 0.5]\n" + extra);
    };
    const Shot s = loadShotFromString(withDomain("  periodic: [x, z]\n  no_slip: [y-, y+]\n  wall_velocity: {y+: [0.1, 0, 0]}\n"),
                                      "shot.yaml", "/tmp");
    EXPECT_EQ(s.sim.scene.periodicAxes, 0b101);
    EXPECT_EQ(s.sim.scene.noSlipFaces, (1 << 2) | (1 << 3));
    EXPECT_FLOAT_EQ(s.sim.scene.wallVelocity[3][0], 0.1f);
    EXPECT_NE(errorOf(withDomain("  open: [x+]\n  periodic: [x]\n")).find("cannot also be open"), std::string::npos);
    EXPECT_NE(errorOf(withDomain("  no_slip: [y-]\n  wall_velocity: {y-: [0, 1, 0]}\n")).find("the y component must be 0"),
              std::string::npos);
    EXPECT_NE(errorOf(withDomain("  wall_velocity: {y+: [1, 0, 0]}\n")).find("list the face in domain.no_slip"),
              std::string::npos);
    EXPECT_NE(errorOf(withDomain("  periodic: [w]\n")).find("domain.periodic[0]: unknown axis (got 'w'"), std::string::npos);
    // 0.5 m in z is more than 2 h = 0.08 m; a 0.05 m domain is not
    const std::string shortZ = replaced("  max: [1, 1, 0.5]\n", "  max: [1, 1, 0.05]\n  periodic: [z]\n");
    std::string y = shortZ;
    y.replace(y.find("max: [0.2, 0.4, 0.5]"), 20, "max: [0.2, 0.4, 0.05]");
    EXPECT_NE(errorOf(y).find("too short to wrap"), std::string::npos) << errorOf(y);
}

TEST(ShotScene, OverpackedDiscEmitterIsAWarning) {
    const std::string e = "    emitters:\n      - {shape: disc, center: [0.5, 0.9, 0.25], normal: [0, -1, 0], radius: 0.05, "
                          "velocity: [0, -1, 0], rate: RATE}\n";
    auto shot = [&](const std::string& rate) {
        std::string x = e;
        x.replace(x.find("RATE"), 4, rate);
        return loadShotFromString(sceneShot("", x), "shot.yaml", sceneDir());
    };
    // 21 lattice points (radius 2.5 spacings) x 1 m/s / 0.02 m = 1,050 particles/s
    EXPECT_TRUE(shot("900").warnings.empty());
    EXPECT_TRUE(shot("1050").warnings.empty());
    const Shot over = shot("5000");
    ASSERT_EQ(over.warnings.size(), 1u);
    EXPECT_NE(over.warnings[0].find("whose 21 lattice points hold 1050/s"), std::string::npos) << over.warnings[0];
    EXPECT_NE(over.warnings[0].find("start 0.21 spacings apart"), std::string::npos) << over.warnings[0];
    // 0.95 spacings apart: a stream that sprays (a probe: WCSPH 1.3x free
    // fall); until 0.3.5 the warning came only at 1.5x 982/s = 1,473/s
    const Shot slightly = shot("1105");
    ASSERT_EQ(slightly.warnings.size(), 1u);
    EXPECT_NE(slightly.warnings[0].find("start 0.95 spacings apart"), std::string::npos) << slightly.warnings[0];
    EXPECT_NE(slightly.warnings[0].find("at most 1050/s at this speed"), std::string::npos) << slightly.warnings[0];
}

// An emitter outside a closed domain made the state non-finite in the second
// frame (the error advised a smaller cfl); refused up front, naming the key.
// The domain is [0, 1] x [0, 1] x [0, 0.5].
TEST(ShotScene, AnEmitterReachingOutsideTheDomainIsAnError) {
    auto emitter = [](const std::string& e) { return sceneShot("", "    emitters:\n      - " + e + "\n"); };
    const std::string box = sceneError(emitter("{shape: box, box: {min: [3, 0.5, 0.1], max: [3.1, 0.6, 0.2]}, rate: 100}"));
    EXPECT_NE(box.find("fluids[0].emitters[0].box: the emitter's box reaches outside the domain along x (got [3, 3.1], "
                       "expected within [0, 1])"),
              std::string::npos)
        << box;
    // a disc whose rim crosses the wall (its centre inside): z 0.45 +- 0.1
    const std::string disc = sceneError(emitter("{shape: disc, center: [0.5, 0.9, 0.45], normal: [0, -1, 0], radius: 0.1, "
                                                "velocity: [0, -1, 0], rate: 100}"));
    EXPECT_NE(disc.find("fluids[0].emitters[0].center: the emitter's disc reaches outside the domain along z"),
              std::string::npos)
        << disc;
    // the same disc facing along z stays within the domain's z (its extent there is 0)
    EXPECT_EQ(sceneError(emitter("{shape: disc, center: [0.5, 0.9, 0.45], normal: [0, 0, 1], radius: 0.1, "
                                 "velocity: [0, 0, -1], rate: 100}")),
              "");
}

TEST(ShotScene, AnEmitterInsideTheFluidIsAWarningNamingItsLine) {
    // An emitter in the pool emits where water already is: a 1 m/s jet
    // reached 11 m/s (WCSPH) and 38 m/s (DFSPH) in a probe (README). The
    // box source is [0, 0, 0] to [0.2, 0.4, 0.5].
    auto shot = [&](const std::string& center) {
        return loadShotFromString(sceneShot("", "    emitters:\n      - {shape: disc, center: " + center +
                                                    ", normal: [1, 0, 0], radius: 0.02, velocity: [1, 0, 0], "
                                                    "rate: 100}\n"),
                                  "shot.yaml", sceneDir());
    };
    EXPECT_TRUE(shot("[0.1, 0.6, 0.25]").warnings.empty());  // above the pool
    const Shot in = shot("[0.1, 0.2, 0.25]");
    ASSERT_EQ(in.warnings.size(), 1u);
    const std::string& w = in.warnings[0];
    EXPECT_NE(w.find("fluids[0].emitters[0]: the emitter's centre [0.1, 0.2, 0.25] is inside box source 1 of fluid "
                     "'water'"),
              std::string::npos)
        << w;
    EXPECT_NE(w.find("shot.yaml:"), std::string::npos) << w;
}

// A collider out of the domain's reach costs nothing: a warning, no level
// set, no collider in the scene. A fill mesh out of reach fills nothing: an
// error. A fill whose box contains the whole domain is cut, not refused.
TEST(ShotScene, MeshesOutOfReachOfTheDomainBuildNothing) {
    const Shot s = loadShotFromString(sceneShot("colliders:\n  - {mesh: cube.obj, transform: {translate: [5, 5, 5]}}\n"),
                                      "shot.yaml", sceneDir());
    EXPECT_TRUE(s.sim.scene.colliders.empty());
    ASSERT_EQ(s.meshes.size(), 1u);
    EXPECT_EQ(s.meshes[0].field, nullptr);
    ASSERT_EQ(s.warnings.size(), 1u);
    EXPECT_NE(s.warnings[0].find("colliders[0].mesh: no part of the collider is within reach of the domain"),
              std::string::npos)
        << s.warnings[0];
    EXPECT_NE(sceneError(sceneShot("", "      - mesh: {file: cube.obj, transform: {translate: [5, 5, 5]}}\n"))
                  .find("fluids[0].sources[1].mesh.file: cube.obj: no part of the mesh is inside the domain"),
              std::string::npos);
    // the same cube moving into the domain is kept (its level set covers
    // where the domain is in its rest frame at every pose); a 30 degree
    // swing about a pivot 3 m away that never brings it in leaves it out
    const Shot moving = loadShotFromString(
        sceneShot("colliders:\n  - {mesh: cube.obj, transform: {scale: 0.2, translate: [-1, 0.2, 0.1]},\n"
                  "     motion: {translate: [{frame: 1, value: [0, 0, 0]}, {frame: 24, value: [1.4, 0, 0]}]}}\n"),
        "shot.yaml", sceneDir());
    EXPECT_EQ(moving.sim.scene.colliders.size(), 1u);
    ASSERT_EQ(moving.meshes.size(), 1u);
    EXPECT_TRUE(moving.meshes[0].field);
    const Shot swing = loadShotFromString(
        sceneShot("colliders:\n  - {mesh: cube.obj, transform: {scale: 0.2, translate: [-3, 0.2, 0.1]},\n"
                  "     motion: {pivot: [-3, 0.3, 0.2], rotate: [{frame: 1, value: [0, 0, 0]}, {frame: 24, value: [0, 30, 0]}]}}\n"),
        "shot.yaml", sceneDir());
    EXPECT_TRUE(swing.sim.scene.colliders.empty());
    // a big cube (x in [-1, 2]) around the 1 x 1 x 0.5 domain: cut to it
    const Shot big = loadShotFromString(
        sceneShot("", "      - mesh: {file: cube.obj, transform: {scale: 3, translate: [-1, -1, -1]}, height: 0.2}\n"),
        "shot.yaml", sceneDir());
    ASSERT_EQ(big.meshes.size(), 1u);
    EXPECT_TRUE(big.meshes[0].clipped);
    EXPECT_TRUE(big.meshes[0].field);
    EXPECT_LT(big.meshes[0].areaInReach, 6 * 9.0);  // less than the whole cube's surface
}

TEST(Shot, MeshFormatByExtensionAndVelocityNeedsPly) {
    const std::string bad = errorOf(kGood, {"outputs.mesh=surface/m.$F4.stl"});
    EXPECT_NE(bad.find("outputs.mesh"), std::string::npos) << bad;
    EXPECT_NE(bad.find(".obj or .ply"), std::string::npos) << bad;
    const Shot obj = loadShotFromString(kGood, "shot.yaml", "/base", {"surface.velocity=true"});
    ASSERT_EQ(obj.warnings.size(), 1u);
    EXPECT_NE(obj.warnings[0].find("surface.velocity"), std::string::npos) << obj.warnings[0];
    EXPECT_NE(obj.warnings[0].find(".ply"), std::string::npos) << obj.warnings[0];
    const Shot ply = loadShotFromString(kGood, "shot.yaml", "/base",
                                        {"surface.velocity=true", "outputs.mesh=surface/m.$F4.ply"});
    EXPECT_TRUE(ply.warnings.empty());
    EXPECT_EQ(ply.meshPath(3), std::filesystem::path("/base/out/test/surface/m.0003.ply"));
}
