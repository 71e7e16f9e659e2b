/// @file reference_scenes.h
/// @brief Reference scenes with error measures, used by the tests and by
/// `sphfx study`: the Martin & Moyce (1952) dam break (n^2 = 2, experiment),
/// a hydrostatic column (analytic p = rho0 g d) and Couette start-up flow
/// between a fixed and a sliding no-slip wall (analytic series solution).
#pragma once

#include "sim_params.h"

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace sphfx {

class FluidSolver;

/// A pool: water (the default fluid) filling a box from its floor (y = 0)
/// to `depth` [m], the domain [0, size] with room above, at `spacing`.
SimParams poolScene(const float size[3], float depth, float spacing);

struct SeriesTZ {
    std::string name;
    std::vector<double> T, Z;  ///< T = t sqrt(2g/a), Z = x_front / a
};

/// Read a digitisation CSV (first line: source, second: header, then T,Z);
/// std::runtime_error naming the file if it cannot be read.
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
    double averageCompression = 0;  ///< mean over the samples of FrameStats::averageCompression
    double largestCompression = 0;  ///< max over the samples of FrameStats::maxDensityError
    double simulatedSeconds = 0;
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

/// Hydrostatic column at rest: depth `depth`, settled `settleSeconds`, then
/// averaged over `averageSeconds` (snapshots every `sampleSeconds`). WCSPH
/// never quite rests: a slow breathing mode (~0.5 s for a 12 cm column) and
/// the acoustic one (4 H / c) stay, so the average must span several
/// breathing periods at a sampling that does not alias the acoustic mode
/// (Solver.HydrostaticColumnSettles, README). Fluid 0 of
/// `base` (its viscosity is raised to at least `minViscosity` to damp the
/// start-up bounce).
struct HydrostaticSetup {
    double depth = 0.12, width = 0.06, spacingDepthLayers = 0;  ///< layers: 0 = base spacing
    double settleSeconds = 0.5, averageSeconds = 1.2, sampleSeconds = 0.01;
    double minViscosity = 0.5;
    SimParams base;
    /// Set: the column stands in a collider tank instead of the domain box:
    /// tank(cavity) is the solid whose open-topped cavity is the box the
    /// column otherwise fills (walls and floor of the domain then 8
    /// spacings away: never reached).
    std::function<std::shared_ptr<const ShapeField>(const Box3& cavity)> tank;
};
struct HydrostaticResult {
    double meanDensityError = 0;   ///< mean over particles and snapshots of |rho/rho0 - 1|
    double maxDensityError = 0;    ///< max over particles deeper than h and snapshots
    double averageCompression = 0;  ///< mean over snapshots of FrameStats::averageCompression
    double largestCompression = 0;  ///< max over snapshots of FrameStats::maxDensityError
    double finalMaxSpeed = 0;       ///< largest speed at the last snapshot [m/s]
    int unconvergedSolves = 0;      ///< pressure solves that hit their iteration limit (DFSPH)
    int pressureLayers = 0;         ///< layers in the lower half that the pressure errors cover
    double collisionsPerSubstep = 0;  ///< particles the colliders projected out, per substep, while averaging
    /// layers in the lower half: RMS of (p - rho0 g d) / (rho0 g d), with
    /// rho0 g d the weight above a particle per unit area, g m (particles
    /// higher up) / A (A the column's cross-section), averaged over the layer
    double pressureRmsError = 0;
    double pressureMaxError = 0;   ///< the same, worst layer
    /// per lower-half layer, bottom first: {height of the layer's floor [m], signed error}
    std::vector<std::pair<double, double>> layerPressureErrors;
    std::size_t particles = 0;
    long substeps = 0;
    double wallSeconds = 0;
};
HydrostaticResult runHydrostatic(const HydrostaticSetup& setup);

/// Couette start-up: fluid at rest between no-slip walls y = 0 (fixed) and
/// y = H (sliding at U along x from t = 0), periodic in x and z. Analytic:
/// u(y,t) = U y/H + sum_n 2U(-1)^n/(n pi) sin(n pi y/H) exp(-n^2 pi^2 nu t/H^2).
/// Profiles compared by layer at t = fractions of the diffusion time H^2/nu.
struct CouetteSetup {
    double gap = 0.02;        ///< H [m]
    double wallSpeed = 0.02;  ///< U [m/s]
    std::vector<double> sampleFractions{0.02, 0.05, 0.1, 0.2, 0.5};
    SimParams base;           ///< fluid 0 (viscosity must be > 0), solver, spacing
};
struct CouetteResult {
    double rmsError = 0;  ///< RMS over layers and sample times of (u - u_exact)/U
    double maxError = 0;
    std::vector<std::vector<double>> simulated, exact;  ///< [sample][layer] u/U
    std::vector<double> layerY;                          ///< [m]
    std::size_t particles = 0;
    long substeps = 0;
    double wallSeconds = 0;
};
double couetteExact(double y, double t, double H, double U, double nu);
CouetteResult runCouette(const CouetteSetup& setup);

} // namespace sphfx
