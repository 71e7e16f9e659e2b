/// @file study.h
/// @brief `sphfx study STUDY.yaml`: a reference scene run over a grid of
/// settings, one row per run in a CSV (settings, particles, substeps, wall
/// seconds, peak memory, error measures, Pareto flag) and a PNG of error
/// against wall time with the Pareto front marked.
///
/// Each grid point runs in a child process (`sphfx study FILE --point K`),
/// so its peak memory is its own (wait4's rusage) and a point that crashes
/// or fails is a row that says so, not the end of the study.
///
/// Study file:
///   scene: dam_break | hydrostatic | couette
///   base: ../dam_break.yaml          # shot whose fluid 0, solver and spacing are used
///   set: [fluids.water.viscosity=1]  # overrides for every run (optional)
///   vary:                            # the grid: every combination, in order
///     particle_spacing: [0.004, 0.003]
///     solver.cfl: [0.2, 0.4]
///   (or a list of such grids, run one after the other: a grid per solver
///   method, each with the keys of its own method)
///   output: ../../out/studies/x      # study.csv, study.png
///   validation: ../../tests/data/validation   # Martin & Moyce CSVs (dam_break)
#pragma once

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace sphfx {

struct StudySpec {
    std::filesystem::path file;
    std::string name;
    std::string scene;
    std::filesystem::path baseShot;
    std::vector<std::string> sets;
    using Grid = std::vector<std::pair<std::string, std::vector<std::string>>>;
    std::vector<Grid> grids;  ///< `vary`: one grid, or a list of them
    /// The keys the grids vary, in first-seen order (the CSV's columns).
    std::vector<std::string> variedKeys() const;
    std::filesystem::path outputDir;
    std::filesystem::path validationDir;
    /// Every combination of each grid, grid after grid, as --set strings
    /// (first key slowest).
    std::vector<std::vector<std::string>> points() const;
};

/// Throws ShotError naming the study file, line and key.
StudySpec loadStudy(const std::filesystem::path& file);

/// Run one point in this process; returns its result as a JSON text.
std::string runStudyPoint(const StudySpec& spec, std::size_t point);

struct StudyOptions {
    bool quiet = false;
    std::string self;  ///< path of the sphfx binary to run points with
    int threads = 0;   ///< per run (0: all cores)
};
/// Run every point (child processes), write study.csv and study.png.
/// Returns the number of failed points.
int runStudy(const StudySpec& spec, const StudyOptions& opt);

/// Indices of the rows on the Pareto front of (seconds, error): no other
/// row is at least as fast and as accurate and better in one.
std::vector<bool> paretoFront(const std::vector<double>& seconds, const std::vector<double>& error);

} // namespace sphfx
