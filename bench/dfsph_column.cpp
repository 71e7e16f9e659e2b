// The DFSPH resting column (issue 11; not a test: prints figures). A
// 0.06 x 0.12 x 0.024 m column (spacing 4 mm, 2,700 particles, mu = 0.01)
// on the floor of a closed box, from the rest lattice, in frames of
// `frame` seconds:
//   dfsph_column [frame seconds = 0.005] [frames = 40]
// Per frame: the density solve's iterations (100 = the limit: it stalled)
// and its final predicted average compression, the measured average and
// largest compression at the frame's end, the largest speed. Measured
// (0.02 50, the step limit from the pressure's wave speed and XSPH of
// dfsph.h): 15 substeps per 0.02 s, ~53 iterations per step, average
// compression 0.050 %, largest 0.11 %, largest speed 60 mm/s at 0.2 s
// (the lattice rearranging) falling to 7 mm/s at 1 s. Before both, the
// same column reached 0.1-0.4 m/s and 1-2.5 % compression.
#include "dfsph.h"
#include "sources.h"

#include <cstdio>
#include <cstdlib>

using namespace sphfx;

int main(int argc, char** argv) {
    double frame = 0.005;
    int frames = 40;
    if (argc > 1) frame = std::atof(argv[1]);
    if (argc > 2) frames = std::atoi(argv[2]);
    SimParams p;
    p.domain.max[0] = 0.06f, p.domain.max[1] = 0.2f, p.domain.max[2] = 0.024f;
    p.particleSpacing = 0.004f;
    p.solver.method = "dfsph";
    p.solver.cfl = 0.2;
    FluidParams f;
    f.restDensity = 1000;
    f.viscosity = 0.01f;
    Box3 b = p.domain;
    b.max[1] = 0.12f;
    f.boxSources.push_back(b);
    p.fluids.push_back(f);
    uint32_t id = 0;
    DfsphSolver s(p, buildInitialParticles(p, id));
    std::printf("frame  t[s]    substeps  density-it mean/max  predicted%%  measured-avg%%  measured-max%%  "
                "max-speed[m/s]\n");
    for (int k = 1; k <= frames; ++k) {
        const FrameStats st = s.advanceTo(frame * k, k);
        std::printf("%5d  %.3f  %8d  %10.1f/%-4d  %10.4f  %13.4f  %13.3f  %14.3g\n", k, frame * k, st.substeps,
                    st.densitySolve.meanIterations(), st.densitySolve.maxIterations, 100 * st.densitySolve.lastError,
                    100 * st.averageCompression, 100 * st.maxDensityError, st.maxSpeed);
    }
    return 0;
}
