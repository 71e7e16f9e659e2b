/// @file sim_params.h
/// @brief Plain, validated-elsewhere parameters of a simulation (SI units).
/// io/ fills these from a shot file; sim/ never sees YAML.
#pragma once

#include "particles.h"
#include "scene.h"

#include <string>
#include <vector>

namespace sphfx {

struct FluidParams {
    std::string name = "fluid";
    float restDensity = 1000.f;  ///< rho0 [kg/m^3]
    float viscosity = 0.f;       ///< dynamic viscosity mu [Pa s] (seed eq. f_visc)
    float stiffness = 1000.f;    ///< k of p = k (rho - rho0) [m^2/s^2]; sound speed c = sqrt(k)
    std::vector<Box3> boxSources;  ///< axis-aligned boxes filled with particles at t = 0
    std::vector<FillSource> fills; ///< meshes and spheres filled at t = 0 (after the boxes)
};

enum class NegativePressure { Clamp, Allow };

struct SolverParams {
    std::string method = "wcsph";
    double cfl = 0.4;               ///< dt <= cfl * h / (c + |v|max) (wcsph), cfl * h / |v|max (dfsph)
    double forceFactor = 0.25;      ///< dt <= forceFactor * sqrt(h / |a|max)
    double viscousFactor = 0.5;     ///< dt <= viscousFactor * h^2 / (15 nu)  (see wcsph.cpp)
    int maxSubsteps = 20000;        ///< per frame; exceeding it is an error unless stretchSubsteps
    /// Opt-in (`max_substeps_policy: stretch`): never more than maxSubsteps
    /// per advance; steps are lengthened to (advance length)/maxSubsteps
    /// even where that breaks the CFL and force limits, and FrameStats
    /// counts those steps. Off: the run stops with an error naming the frame.
    bool stretchSubsteps = false;
    float restitution = 0.f;        ///< normal-velocity restitution at the domain walls, [0,1]
    float kernelRatio = 2.f;        ///< h = kernelRatio * particle spacing
    double artificialViscosity = 0.05;  ///< Monaghan alpha (wcsph.cpp); 0 = the seed's equations only
    bool wallGhosts = true;         ///< mirror particles behind the walls (sph_core.h)
    /// Mesh colliders add their solid skin to density and pressure
    /// (sph_core.h); off: they only project particles out (the seed's rule).
    bool colliderBoundary = true;
    NegativePressure negativePressure = NegativePressure::Clamp;
    // DFSPH (dfsph.h)
    double maxDensityError = 0.0005;     ///< stop the density solve at this average compression
    double maxDivergenceError = 0.001;   ///< stop the divergence solve at this average compression rate x dt
    int minDensityIterations = 2, maxDensityIterations = 100;
    int minDivergenceIterations = 1, maxDivergenceIterations = 100;
    double maxDt = 0.005;                ///< [s] longest substep
    /// XSPH velocity smoothing per substep (dfsph.h): v_i += xsph sum_j
    /// 2 m_j / (rho_i + rho_j) (v_j - v_i) W_ij. It damps the lattice's
    /// odd-even mode, which neither pressure solve sees.
    double xsph = 0.05;
    /// [s] simulated before the first frame (pipeline/sim_stage.cpp): the
    /// run starts at t = -prerollSeconds, so the first frame (t = 0) is the
    /// state after it, not the filled lattice. 0: the first frame is the fill.
    double prerollSeconds = 0;
};

struct SimParams {
    Box3 domain;
    float gravity[3] = {0.f, -9.81f, 0.f};  ///< [m/s^2]
    float particleSpacing = 0.01f;          ///< lattice spacing s [m]
    double fps = 24.0;
    std::vector<FluidParams> fluids;
    SolverParams solver;
    SceneParams scene;  ///< colliders, emitters, forces, open faces (scene.h)

    float kernelRadius() const { return solver.kernelRatio * particleSpacing; }
};

} // namespace sphfx
