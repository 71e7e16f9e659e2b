// DFSPH against WCSPH on one dam break (issue 11's trade; not a test:
// prints figures). A 0.08 x 0.16 x 0.04 m column at 4 mm (8,000 particles,
// mu = 0.001) released in a 0.32 x 0.2 x 0.04 m tank, 0.4 s in 20 frames:
//   dfsph_dam_break dfsph            (cfl 0.2: the limit dfsph.h measured)
//   dfsph_dam_break wcsph STIFFNESS  (cfl 0.4, the shot default)
// Prints every 5th frame's front, compression and largest speed, then the
// wall time, substeps, the average compression over the frames' ends, the
// largest, and DFSPH's iterations per substep.
#include "dfsph.h"
#include "solver.h"
#include "sources.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

using namespace sphfx;

int main(int argc, char** argv) {
    const std::string method = argc > 1 ? argv[1] : "dfsph";
    const double k = argc > 2 ? std::atof(argv[2]) : 1000.0;
    if (method != "dfsph" && method != "wcsph") {
        std::fprintf(stderr, "usage: dfsph_dam_break dfsph | wcsph STIFFNESS\n");
        return 2;
    }
    SimParams p;
    p.domain.max[0] = 0.32f, p.domain.max[1] = 0.2f, p.domain.max[2] = 0.04f;
    p.particleSpacing = 0.004f;
    p.solver.method = method;
    p.solver.cfl = method == "dfsph" ? 0.2 : 0.4;
    p.fps = 50;
    FluidParams f;
    f.restDensity = 1000;
    f.viscosity = 0.001f;
    f.stiffness = float(k);
    Box3 b = p.domain;
    b.max[0] = 0.08f, b.max[1] = 0.16f;
    f.boxSources.push_back(b);
    p.fluids.push_back(f);
    uint32_t id = 0;
    ParticleFrame init = buildInitialParticles(p, id);
    // DFSPH is not a registered method yet (dfsph.h): created directly.
    std::unique_ptr<FluidSolver> s = method == "dfsph" ? std::make_unique<DfsphSolver>(p, std::move(init))
                                                       : makeSolver(p, std::move(init));
    const auto t0 = std::chrono::steady_clock::now();
    const int frames = 20;
    double average = 0, largest = 0, iterations = 0;
    long substeps = 0;
    for (int fr = 1; fr <= frames; ++fr) {
        const FrameStats st = s->advanceTo(fr * 0.02, fr);
        average += st.averageCompression / frames;
        largest = std::max(largest, st.maxDensityError);
        substeps += st.substeps;
        iterations += double(st.densitySolve.iterations + st.divergenceSolve.iterations);
        double front = 0;
        for (float x : s->particles().px) front = std::max(front, double(x));
        if (fr % 5 == 0)
            std::printf("frame %2d  front %.4f m  average compression %.4f %%  largest %.3f %%  speed %.3f m/s\n", fr,
                        front, 100 * st.averageCompression, 100 * st.maxDensityError, st.maxSpeed);
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::string label = method == "wcsph" ? method + " k " + std::to_string(int(k)) : method;
    std::printf("%s: %zu particles, %.2f s wall, %ld substeps, average compression %.4f %%, largest %.3f %%, "
                "%.1f iterations per substep\n",
                label.c_str(), s->particles().size(), wall, substeps, 100 * average, 100 * largest,
                substeps ? iterations / double(substeps) : 0.0);
    return 0;
}
