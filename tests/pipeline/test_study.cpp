// `sphfx study`: grid expansion, child runs, CSV rows, failed points,
// Pareto front, the plot.
#include "errors.h"
#include "study.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

using namespace sphfx;
namespace fs = std::filesystem;

TEST(Study, ParetoFrontKeepsOnlyUndominatedRuns) {
    //            fast+bad  slow+good  dominated  tie-on-time-better  nan
    const std::vector<double> t{1, 10, 12, 10, NAN}, e{0.5, 0.1, 0.2, 0.05, 0.01};
    const auto f = paretoFront(t, e);
    EXPECT_EQ(f, (std::vector<bool>{true, false, false, true, false}));
}

TEST(Study, RunsEveryPointInAChildAndWritesCsvAndPlot) {
    const fs::path d = fs::temp_directory_path() / ("sphfx_study_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    std::ofstream(d / "study.yaml") << "name: tiny\nscene: couette\nbase: " << SPHFX_CONFIGS_DIR << R"(/dam_break.yaml
set: [fluids.water.viscosity=1, fluids.water.stiffness=1, particle_spacing=0.002]
vary:
  solver.kernel_ratio: [2, 3]
  solver.max_substeps: [100000, 50]
output: out
validation: )" << SPHFX_VALIDATION_DIR << "\n";
    const StudySpec spec = loadStudy(d / "study.yaml");
    ASSERT_EQ(spec.points().size(), 4u);
    EXPECT_EQ(spec.points()[1], (std::vector<std::string>{"solver.kernel_ratio=2", "solver.max_substeps=50"}));
    const std::string cmd = std::string(SPHFX_BINARY) + " study -q " + (d / "study.yaml").string() + " 2>&1";
    const int st = std::system(cmd.c_str());
    EXPECT_EQ(WEXITSTATUS(st), 3);  // two points fail (max_substeps 50): the study says so
    std::ifstream in(d / "out/study.csv");
    std::vector<std::string> lines;
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    ASSERT_EQ(lines.size(), 5u);
    EXPECT_EQ(lines[0].rfind("study,scene,solver.kernel_ratio,solver.max_substeps,status,particles,substeps,"
                             "wall_seconds,peak_rss_mib,error,",
                             0),
              0u)
        << lines[0];
    EXPECT_NE(lines[1].find(",ok,"), std::string::npos) << lines[1];
    EXPECT_NE(lines[2].find("failed (exit 3)"), std::string::npos) << lines[2];
    EXPECT_NE(lines[2].find("max_substeps = 50"), std::string::npos) << lines[2];
    // the measured error is a real number well below 1 (U) for the ok rows
    std::stringstream row(lines[1]);
    std::vector<std::string> cells;
    for (std::string c; std::getline(row, c, ',');) cells.push_back(c);
    const double err = std::stod(cells[9]);
    EXPECT_GT(err, 0.0);
    EXPECT_LT(err, 0.05);
    EXPECT_GT(std::stod(cells[8]), 1.0);  // peak RSS of the child, MiB
    EXPECT_TRUE(fs::exists(d / "out/study.png"));
    EXPECT_GT(fs::file_size(d / "out/study.png"), 10000u);
    fs::remove_all(d);
}

TEST(Study, BadStudyFileNamesLineAndKey) {
    const fs::path d = fs::temp_directory_path() / ("sphfx_study_bad_" + std::to_string(::getpid()));
    fs::create_directories(d);
    std::ofstream(d / "s.yaml") << "scene: tsunami\nbase: x.yaml\nvary: {a: [1]}\noutput: o\n";
    try {
        loadStudy(d / "s.yaml");
        FAIL();
    } catch (const std::exception& e) {
        EXPECT_NE(std::string(e.what()).find("s.yaml:1:8: scene: unknown scene (got 'tsunami'"), std::string::npos)
            << e.what();
    }
    std::ofstream(d / "t.yaml") << "scene: couette\nbase: " << SPHFX_CONFIGS_DIR
                                << "/dam_break.yaml\nvary: {solver.cfll: [1]}\noutput: o\n";
    try {
        loadStudy(d / "t.yaml");
        FAIL();
    } catch (const std::exception& e) {
        EXPECT_NE(std::string(e.what()).find("solver.cfll: unknown key"), std::string::npos) << e.what();
    }
    // A wrong type is a shot-style error (exit 2, line and key), not a bare
    // yaml-cpp conversion message.
    std::ofstream(d / "u.yaml") << "scene: couette\nbase: [1, 2]\nvary: {solver.cfl: [0.3]}\noutput: o\n";
    try {
        loadStudy(d / "u.yaml");
        FAIL();
    } catch (const ShotError& e) {
        EXPECT_NE(std::string(e.what()).find("u.yaml:2:7: base: wrong type (got a list of 2, expected a string)"),
                  std::string::npos)
            << e.what();
    }
    const std::string cmd = std::string(SPHFX_BINARY) + " study " + (d / "u.yaml").string() + " > /dev/null 2>&1";
    const int st = std::system(cmd.c_str());
    EXPECT_EQ(WEXITSTATUS(st), 2);
    fs::remove_all(d);
}

// The dam-break scene reads all three digitisations (a study once failed
// every point because it looked for other file names).
TEST(Study, DamBreakPointComparesAgainstAllThreeDigitisations) {
    const fs::path d = fs::temp_directory_path() / ("sphfx_study_db_" + std::to_string(::getpid()));
    fs::create_directories(d);
    std::ofstream(d / "study.yaml") << "scene: dam_break\nbase: " << SPHFX_CONFIGS_DIR
                                    << "/dam_break.yaml\nset: [solver.max_substeps=100000]\nvary: {particle_spacing: [0.005]}\n"
                                    << "output: out\nvalidation: " << SPHFX_VALIDATION_DIR << "\n";
    const std::string json = runStudyPoint(loadStudy(d / "study.yaml"), 0);
    for (const char* key : {"\"rms_a1125in_pysph\":", "\"rms_a225in_pysph\":", "\"rms_lethe\":", "\"rms_unshifted\":"})
        EXPECT_NE(json.find(key), std::string::npos) << key << " in " << json;
    const auto at = json.find("\"error\":");
    ASSERT_NE(at, std::string::npos);
    const double err = std::stod(json.substr(at + 8));
    std::printf("dam break at 5 mm (800 particles): mean RMS %.4f\n", err);
    EXPECT_GT(err, 0.0);
    EXPECT_LT(err, 0.15);  // coarse (10 particles across the column), still within 15 %
    fs::remove_all(d);
}

TEST(Study, HydrostaticPointListsTheLayerErrorsItsRmsIsMadeOf) {
    // The column's `error` is an RMS over the lower-half layers; the CSV also
    // lists each layer's signed error (bottom first), so a reader can tell a
    // bias of every layer (WCSPH k = 1600 at 8 mm: all six 4-8 % high) from
    // one bad layer. Their RMS is the `error`.
    const fs::path d = fs::temp_directory_path() / ("sphfx_study_layers_" + std::to_string(::getpid()));
    fs::create_directories(d);
    std::ofstream(d / "study.yaml") << "scene: hydrostatic\nbase: " << SPHFX_CONFIGS_DIR << R"(/dam_break.yaml
set: [solver.max_substeps=1000000, particle_spacing=0.008]
vary:
  fluids.water.stiffness: [400]
output: out
)";
    const StudySpec spec = loadStudy(d / "study.yaml");
    const nlohmann::json r = nlohmann::json::parse(runStudyPoint(spec, 0));
    ASSERT_TRUE(r.contains("layer_pressure_errors")) << r.dump();
    std::istringstream in(r.at("layer_pressure_errors").get<std::string>());
    std::vector<double> layers;
    for (double e; in >> e;) layers.push_back(e);
    ASSERT_GE(layers.size(), 4u) << r.dump();
    double sum2 = 0;
    for (double e : layers) sum2 += e * e;
    EXPECT_NEAR(std::sqrt(sum2 / double(layers.size())), r.at("error").get<double>(), 1e-4) << r.dump();
    double worst = 0;
    for (double e : layers) worst = std::max(worst, std::fabs(e));
    EXPECT_NEAR(worst, r.at("pressure_max").get<double>(), 1e-4) << r.dump();
    fs::remove_all(d);
}

// `vary` as a list of grids: one per solver method, each with its own keys
// (fluids.water.stiffness is WCSPH's, max_density_error DFSPH's), in one
// study and one CSV; a DFSPH point runs the dam break through the registry.
TEST(Study, AListOfGridsRunsBothSolversInOneStudy) {
    const fs::path d = fs::temp_directory_path() / ("sphfx_study_grids_" + std::to_string(::getpid()));
    fs::create_directories(d);
    std::ofstream(d / "study.yaml") << "scene: dam_break\nbase: " << SPHFX_CONFIGS_DIR << R"(/dam_break.yaml
set: [solver.max_substeps=100000, particle_spacing=0.005]
vary:
  - {solver.method: [wcsph], fluids.water.stiffness: [100, 400]}
  - {solver.method: [dfsph], solver.max_density_error: [0.001]}
output: out
validation: )" << SPHFX_VALIDATION_DIR << "\n";
    const StudySpec spec = loadStudy(d / "study.yaml");
    ASSERT_EQ(spec.points().size(), 3u);
    EXPECT_EQ(spec.points()[2], (std::vector<std::string>{"solver.method=dfsph", "solver.max_density_error=0.001"}));
    EXPECT_EQ(spec.variedKeys(),
              (std::vector<std::string>{"solver.method", "fluids.water.stiffness", "solver.max_density_error"}));
    const std::string json = runStudyPoint(spec, 2);
    const auto at = json.find("\"error\":");
    ASSERT_NE(at, std::string::npos) << json;
    const double err = std::stod(json.substr(at + 8));
    std::printf("dfsph dam break at 5 mm (800 particles): mean RMS %.4f\n", err);
    EXPECT_GT(err, 0.0);
    EXPECT_LT(err, 0.15);  // the WCSPH point's bound above
    // a grid that gives stiffness under dfsph is refused before anything runs
    std::ofstream(d / "bad.yaml") << "scene: dam_break\nbase: " << SPHFX_CONFIGS_DIR
                                  << "/dam_break.yaml\nvary:\n  - {solver.method: [dfsph], fluids.water.stiffness: [100]}\n"
                                  << "output: out\n";
    try {
        loadStudy(d / "bad.yaml");
        ADD_FAILURE() << "stiffness under dfsph was accepted";
    } catch (const ShotError& e) {
        EXPECT_NE(std::string(e.what()).find("fluids[0].stiffness: applies only to solver.method: wcsph"),
                  std::string::npos)
            << e.what();
    }
    fs::remove_all(d);
}
