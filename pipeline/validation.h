/// @file validation.h
/// @brief Reference scenes measured against experiment: the Martin & Moyce
/// (1952) dam break, n^2 = 2. Used by the tests and (later) `sphfx study`.
#pragma once

#include "sim_params.h"

#include <filesystem>
#include <string>
#include <vector>

namespace sphfx {

struct SeriesTZ {
    std::string name;
    std::vector<double> T, Z;  ///< T = t sqrt(2g/a), Z = x_front / a
};

/// Read a digitisation CSV (first line: source, second: header, then T,Z).
SeriesTZ readMartinMoyceCsv(const std::filesystem::path& file);

struct DamBreakSetup {
    double columnWidth = 0.05;   ///< a [m]; the column is a wide and 2a high
    double spacing = 0.0025;     ///< particle spacing [m]
    int depthLayers = 4;         ///< particle layers across the (thin) tank
    double tankLength = 5.0;     ///< in column widths
    double maxT = 3.0;           ///< simulate until T = maxT
    double sampleT = 0.05;       ///< front sampled every sampleT
    SimParams base;              ///< fluid and solver settings (domain, sources are set here)
};

struct DamBreakResult {
    SeriesTZ front;
    std::size_t particles = 0;
    long substeps = 0;
    double wallSeconds = 0;
};

/// Run the dam break and sample the surge front (analysis.h, surgeFrontX
/// with one particle layer across the depth as the minimum slab count).
DamBreakResult runDamBreak(const DamBreakSetup& setup);

struct FitError {
    double rms = 0, max = 0;  ///< relative: (Z_sim - Z_exp) / Z_exp
    int points = 0;
};
/// Compare a simulated series against an experimental one at the
/// experiment's points with T in (0, maxT] (simulation linearly
/// interpolated; `shiftT` is added to simulated T).
FitError compareFront(const SeriesTZ& sim, const SeriesTZ& exp, double maxT, double shiftT = 0);

} // namespace sphfx
