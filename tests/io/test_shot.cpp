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
    EXPECT_NE(errorOf(kGood, {"fluids.oil.viscosity=1"}).find("no list item 'oil'"), std::string::npos);
    EXPECT_NE(errorOf(kGood, {"nonsense"}).find("expected key.path=value"), std::string::npos);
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
