// Solver throughput on a dam break from rest (not a test: prints figures).
//   bench_solver [particles ...] [--rounds R] [--substeps N] [--threads T[,T...]]
//                [--domain-scale K[,K...]] [--warmup S] [--method wcsph|dfsph] [--stiffness K] [--flow T] [--cfl C] [--scene dam|block]
// --warmup S: seconds of flow before measuring (0.02: the front has formed;
// 0 measures from the lattice at rest: the only choice at 10M particles,
// whose 0.02 s take ~600 substeps of ~2.5 s here).
// --rounds R, --substeps N: every size is timed in R rounds (3) of N
// substeps (40), the sizes in turn within each round. Printed: the median
// of the rounds and their range (40 substeps of 10k particles are ~45 ms).
// --domain-scale K: the same fluid in a domain K times larger along each
// axis (K^3 the volume; the walls at x, y, z = 0 stay where they are).
// --threads T: at most T threads. A comma list of thread counts or of
// domain scales runs every size once per value, each run in its own
// arena, all of them taking their turns in every round, and prints per
// size the last value's speed over the first's (the median of the
// rounds' ratios): 2 threads over 1 (--threads 1,2) or the large domain
// over the tight one (--domain-scale 1,10) measured side by side. With
// several thread counts each round of each run is followed by two
// controls in its arena (controlRates: arithmetic alone, and a stream
// through the shared caches), printed as the same ratio: what the machine
// gave two threads over one at that moment.
// --method: the solver (default wcsph; DFSPH at the shot defaults: cfl 0.1,
// max_density_error 0.05 %; WCSPH's stiffness is (10 v_max)^2).
// --stiffness K: WCSPH's k [m^2/s^2] instead of (10 v_max)^2.
// --flow T: instead, T seconds of flow from rest in frames of 1/60 s:
// wall seconds per simulated second and the run's average compression (the
// mean over frames of mean max(rho/rho0 - 1, 0)) and largest (issue 11's
// measure: DFSPH against WCSPH at the stiffness of the same compression).
// --cfl C: the CFL number instead of the default (0.4 WCSPH, 0.1 DFSPH).
// --scene block: issue 11's peer scene instead of the dam break: a 1 m^3
// block of water at spacing 1/39 m (39^3 = 59,319 particles) in the corner
// x, y, z in [0, 1] m of a 4 x 3 x 1.5 m tank (y up); the size argument is
// ignored. SPlisHSPlasH's DFSPH on it (issue 11): 1.2x faster than our WCSPH
// at k = 20000.
// For each size: particle-steps per second (timed after a first 1/2400 s,
// whose substeps and wall time are printed apart as the start), the share of time per phase,
// and bytes of solver state per particle; DFSPH also its Jacobi iterations
// per substep (density + divergence) and particle-iterations per second.
#include "solver.h"
#include "sources.h"

#include <fmt/format.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

using namespace sphfx;

namespace {
SimParams damBreak(std::size_t target, float domainScale) {
    // Column a x 2a x a in a tank 4a x 2.5a x a (a 3D dam break); spacing from the count.
    const double a = 0.2;
    const double vol = a * 2 * a * a;
    SimParams p;
    p.particleSpacing = float(std::cbrt(vol / double(target)));
    const float s = p.particleSpacing;
    const float d = std::round(float(a) / s) * s;
    const float w = std::round(float(a) / s) * s;
    p.domain.min[0] = p.domain.min[1] = p.domain.min[2] = 0;
    p.domain.max[0] = 4 * w;
    p.domain.max[1] = 2.5f * w;
    p.domain.max[2] = d;
    for (int a = 0; a < 3; ++a) p.domain.max[a] *= domainScale;
    FluidParams f;
    f.restDensity = 1000;
    f.viscosity = 0.001f;
    f.stiffness = float(std::pow(10 * std::sqrt(2 * 9.81 * 2 * a), 2));
    Box3 b;
    b.min[0] = b.min[1] = b.min[2] = 0;
    b.max[0] = w;
    b.max[1] = 2 * w;
    b.max[2] = d;
    f.boxSources.push_back(b);
    p.fluids.push_back(f);
    return p;
}
SimParams peerBlock() {
    SimParams p;
    p.particleSpacing = 1.0f / 39;
    p.domain.min[0] = p.domain.min[1] = p.domain.min[2] = 0;
    p.domain.max[0] = 4;
    p.domain.max[1] = 3;
    p.domain.max[2] = 1.5f;
    FluidParams f;
    f.restDensity = 1000;
    f.viscosity = 0.001f;
    f.stiffness = 20000;
    Box3 b;
    b.min[0] = b.min[1] = b.min[2] = 0;
    b.max[0] = b.max[1] = b.max[2] = 1;
    f.boxSources.push_back(b);
    p.fluids.push_back(f);
    return p;
}

/// Tasks per second of the two controls (controlRates, below).
struct Control {
    double arithmetic = 0, stream = 0;
};

/// One size at one thread count and domain scale, timed in rounds.
struct Run {
    int threads = 0;  // 0: no arena of its own
    float scale = 1;
    std::unique_ptr<tbb::task_arena> arena;
    template <class F>
    void run(F&& f) {
        if (arena) arena->execute(f);
        else f();
    }
    std::size_t n = 0;
    std::unique_ptr<FluidSolver> solver;
    double t = 0, startMs = 0, wall = 0;
    int startSteps = 0, done = 0;
    long iterations = 0;
    PhaseSeconds ph;
    std::vector<double> rates;  // M particle-steps/s per round
    std::vector<Control> control;  // per round (controlRates, after it)
};

/// What the machine gives two threads over one at the moment, timed in the
/// same arena right after each round of a run, in tasks per second:
/// arithmetic alone (64 tasks of a dependent chain of multiply-adds:
/// nothing shared, one join), and a stream through the caches the cores
/// share (1,024 tasks, each a dot product over 1/64 of two 2 MiB arrays,
/// the slices in turn 16 times over: 4 MiB between two visits of a slice,
/// more than a core's own cache holds, as the solver's integration streams
/// its particles at 60k). On an idle host two threads do both ~2x as fast
/// as one; less when the host takes time or clock from the second core
/// (arithmetic) or a neighbour's traffic the shared caches (stream). After
/// the round, not before it: a core that has just idled through a
/// one-thread round needs a while to reach its clock.
Control controlRates() {
    constexpr int kChains = 64, kChain = 250000, kSlices = 64, kPasses = 16;
    constexpr std::size_t kFloats = std::size_t(1) << 19, kSlice = kFloats / kSlices;
    static const std::vector<float> x(kFloats, 1.f), y(kFloats, 0.5f);
    auto time = [](int tasks, auto&& task) {
        std::vector<double> out(static_cast<std::size_t>(tasks));
        const auto t0 = std::chrono::steady_clock::now();
        tbb::parallel_for(0, tasks, [&](int k) { out[std::size_t(k)] = task(k); }, tbb::simple_partitioner());
        const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        double sink = 0;
        for (double v : out) sink += v;
        return sink > 0 ? tasks / wall : 0;  // (sink: the work is not optimised away)
    };
    Control c;
    c.arithmetic = time(kChains, [](int k) {
        double v = 1.0 + 1e-3 * k;
        for (int i = 0; i < kChain; ++i) v = v * 0.999999 + 1e-6;
        return v;
    });
    c.stream = time(kSlices * kPasses, [](int k) {
        const std::size_t at = std::size_t(k % kSlices) * kSlice;
        float s[8] = {};
        for (std::size_t i = at; i < at + kSlice; i += 8)
            for (int l = 0; l < 8; ++l) s[l] += x[i + std::size_t(l)] * y[i + std::size_t(l)];
        return double(s[0] + s[1] + s[2] + s[3] + s[4] + s[5] + s[6] + s[7]);
    });
    return c;
}

std::vector<double> parseList(const char* s) {
    std::vector<double> v;
    for (const char* p = s; *p;) {
        char* end = nullptr;
        v.push_back(std::strtod(p, &end));
        if (end == p) return {std::nan("")};  // refused by the checks in main
        p = *end == ',' ? end + 1 : end;
        if (*end && *end != ',') return {std::nan("")};
    }
    return v;
}
std::string label(int threads, float scale) {
    return fmt::format("{}{}: ", threads ? fmt::format("{} thread{}", threads, threads > 1 ? "s" : "") : "default threads",
                       scale != 1 ? fmt::format(", domain x{}", scale) : "");
}
} // namespace

constexpr const char* kUsage =
    "usage: bench_solver [particles ...] [--rounds R] [--substeps N] [--threads T[,T...]]\n"
    "                    [--domain-scale K[,K...]] [--warmup S] [--method wcsph|dfsph] [--stiffness K] [--flow T] [--cfl C]\n"
    "                    [--scene dam|block]\n"
    "(the options are described at the top of bench/bench_solver.cpp and in the README's Speed section)\n";

int main(int argc, char** argv) {
    std::vector<std::size_t> sizes;
    int substeps = 40;
    std::vector<double> threadList, scaleList;  // --threads, --domain-scale: one value or a comma list
    double warmup = 0.02;
    int rounds = 3;
    std::string method = "wcsph";
    double stiffness = 0, flow = 0, cfl = 0;
    bool block = false;
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--substeps") && i + 1 < argc) substeps = std::atoi(argv[++i]);
        else if (!std::strcmp(argv[i], "--rounds") && i + 1 < argc) rounds = std::max(1, std::atoi(argv[++i]));
        else if (!std::strcmp(argv[i], "--threads") && i + 1 < argc) threadList = parseList(argv[++i]);
        else if (!std::strcmp(argv[i], "--domain-scale") && i + 1 < argc) scaleList = parseList(argv[++i]);
        else if (!std::strcmp(argv[i], "--warmup") && i + 1 < argc) warmup = std::atof(argv[++i]);
        else if (!std::strcmp(argv[i], "--method") && i + 1 < argc) method = argv[++i];
        else if (!std::strcmp(argv[i], "--stiffness") && i + 1 < argc) stiffness = std::atof(argv[++i]);
        else if (!std::strcmp(argv[i], "--flow") && i + 1 < argc) flow = std::atof(argv[++i]);
        else if (!std::strcmp(argv[i], "--cfl") && i + 1 < argc) cfl = std::atof(argv[++i]);
        else if (!std::strcmp(argv[i], "--scene") && i + 1 < argc) {
            const std::string scene = argv[++i];
            if (scene != "dam" && scene != "block") {
                std::fprintf(stderr, "bench_solver: --scene %s: dam or block\n", scene.c_str());
                return 2;
            }
            block = scene == "block";
        }
        else if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) {
            std::printf("%s", kUsage);
            return 0;
        } else {
            char* end = nullptr;
            const unsigned long long n = std::strtoull(argv[i], &end, 10);
            if (argv[i][0] == '-' || *end || n == 0) {
                std::fprintf(stderr, "bench_solver: %s: not an option or a particle count\n%s", argv[i], kUsage);
                return 2;
            }
            sizes.push_back(n);
        }
    }
    if (method != "wcsph" && method != "dfsph") {
        std::fprintf(stderr, "bench_solver: --method %s: wcsph or dfsph\n", method.c_str());
        return 2;
    }
    if (sizes.empty()) sizes = {10000, 60000, 1000000};
    if (block) sizes = {59319};
    if (scaleList.empty()) scaleList = {1};
    for (double v : threadList)
        if (!(v >= 1) || v != std::floor(v)) return std::fprintf(stderr, "bench_solver: --threads: whole numbers >= 1\n"), 2;
    for (double v : scaleList)
        if (!(v > 0)) return std::fprintf(stderr, "bench_solver: --domain-scale: positive numbers\n"), 2;
    if (flow > 0 && (threadList.size() > 1 || scaleList.size() > 1))
        return std::fprintf(stderr, "bench_solver: --flow takes one --threads and one --domain-scale\n"), 2;
    // One thread count: a global limit. Several: each run in an arena of its own.
    std::unique_ptr<tbb::global_control> gc;
    if (threadList.size() == 1)
        gc = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, int(threadList[0]));
    const bool arenas = threadList.size() > 1;
    if (!arenas) threadList = {0};  // 0: the default (or the global limit)
    const bool dfsph = method == "dfsph";
    if (flow == 0)
        std::printf("%10s %10s %12s %8s %8s %8s %8s %10s%s\n", "particles", "substeps", "Mpsteps/s", "sort%", "dens%",
                    "force%", "integ%", "B/particle", dfsph ? "   it/step   Mpit/s" : "");
    std::vector<Run> runs;
    for (std::size_t target : sizes)
    for (double scale : scaleList)
    for (double threads : threadList) {
        Run r;
        r.threads = int(threads);
        r.scale = float(scale);
        if (arenas) r.arena = std::make_unique<tbb::task_arena>(r.threads);
        SimParams p = block ? peerBlock() : damBreak(target, r.scale);
        p.solver.method = method;
        if (dfsph) p.solver.cfl = 0.1;  // the shot reader's default under DFSPH
        if (cfl > 0) p.solver.cfl = float(cfl);
        if (stiffness > 0) p.fluids[0].stiffness = float(stiffness);
        uint32_t id = 0;
        ParticleFrame init = buildInitialParticles(p, id);
        const std::size_t n = init.size();
        std::unique_ptr<FluidSolver> solver;
        r.run([&] { solver = makeSolver(p, std::move(init)); });
        if (flow > 0) {
            const int frames = std::max(1, int(std::lround(flow * 60)));
            double avg = 0, largest = 0;
            long steps = 0, iterations = 0, densityIterations = 0;
            const auto t0 = std::chrono::steady_clock::now();
            for (int f = 1; f <= frames; ++f) {
                const FrameStats st = solver->advanceTo(double(f) / 60, f);
                avg += st.averageCompression / frames;
                largest = std::max(largest, st.maxDensityError);
                steps += st.substeps;
                iterations += st.densitySolve.iterations + st.divergenceSolve.iterations;
                densityIterations += st.densitySolve.iterations;
            }
            const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            std::printf("%s %zu particles, k %.0f, cfl %.2f: %.3f s of flow in %.2f s wall (%.1f s per simulated s), %ld "
                        "substeps, %.1f iterations each (density %.1f), average compression %.4f %%, largest %.3f %%\n",
                        method.c_str(), n, dfsph ? 0.0 : double(p.fluids[0].stiffness), p.solver.cfl, double(frames) / 60, wall,
                        wall * 60 / frames, steps, steps ? double(iterations) / steps : 0.0,
                        steps ? double(densityIterations) / steps : 0.0, 100 * avg, 100 * largest);
            std::fflush(stdout);
            continue;
        }
        // Warm up (0.02 s of flow by default: the front has formed), then
        // take the start: the first 1/2400 s is timed apart, since the
        // solver's first substep grows its arrays and thread-local buffers
        // and (at --warmup 0) sorts the lattice out of its construction
        // order: beyond what the same substeps cost later, 3-10 ms at 10k
        // and 60k particles (10-15 % of 40 substeps of 10k), 0.7-1.1 s at
        // 10M (2-3 % of 40 substeps there).
        r.n = n;
        r.run([&] {
            if (warmup > 0) solver->advanceTo(warmup, 0);
            r.t = warmup + 1.0 / 2400;
            const auto s0 = std::chrono::steady_clock::now();
            r.startSteps = solver->advanceTo(r.t, 1).substeps;
            r.startMs = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - s0).count();
        });
        r.solver = std::move(solver);
        runs.push_back(std::move(r));
    }
    // The sizes in turn, round after round, so that the host's slow changes
    // (a neighbour's load: this machine's 10k figure moved 20 % within
    // minutes) fall on every size alike; per size the median of its rounds.
    for (int round = 0; round < rounds; ++round)
        for (Run& r : runs) {
            int done = 0;
            double wall = 0;
            r.run([&] {
                const auto t0 = std::chrono::steady_clock::now();
                while (done < substeps) {
                    r.t += 1.0 / 2400;
                    const FrameStats st = r.solver->advanceTo(r.t, 1);
                    done += st.substeps;
                    r.ph.sort += st.phases.sort;
                    r.ph.density += st.phases.density;
                    r.ph.forces += st.phases.forces;
                    r.ph.integrate += st.phases.integrate;
                    r.iterations += st.densitySolve.iterations + st.divergenceSolve.iterations;
                }
                wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            });
            if (arenas) r.run([&] { r.control.push_back(controlRates()); });
            r.done += done;
            r.wall += wall;
            r.rates.push_back(double(r.n) * done / wall / 1e6);
        }
    auto median = [](std::vector<double> q) {
        std::sort(q.begin(), q.end());
        return q.size() % 2 ? q[q.size() / 2] : 0.5 * (q[q.size() / 2 - 1] + q[q.size() / 2]);
    };
    for (Run& r : runs) {
        std::vector<double> q = r.rates;
        std::sort(q.begin(), q.end());
        const double tot = r.ph.total();
        if (arenas || scaleList.size() > 1) std::printf("%s", label(r.threads, r.scale).c_str());
        std::printf("%10zu %10d %12.2f %8.1f %8.1f %8.1f %8.1f %10.1f", r.n, r.done, median(q), 100 * r.ph.sort / tot,
                    100 * r.ph.density / tot, 100 * r.ph.forces / tot, 100 * r.ph.integrate / tot,
                    r.solver->bytesPerParticle());
        if (dfsph)
            std::printf(" %9.1f %8.2f", double(r.iterations) / r.done, double(r.n) * r.iterations / r.wall / 1e6);
        std::printf("   (rounds %.2f-%.2f; start: %d substeps in %.1f ms)\n", q.front(), q.back(), r.startSteps,
                    r.startMs);
        std::fflush(stdout);
    }
    // Ratios within a round (the two runs minutes apart at most): the last
    // thread count over the first, the last domain scale over the first.
    auto ratio = [&](const Run& a, const Run& b, const char* what) {
        std::vector<double> q;
        for (std::size_t k = 0; k < a.rates.size(); ++k) q.push_back(b.rates[k] / a.rates[k]);
        const auto [lo, hi] = std::minmax_element(q.begin(), q.end());
        std::printf("%zu particles, %s: %.2fx (median of %zu rounds; %.2f-%.2f)\n", a.n, what, median(q), q.size(), *lo,
                    *hi);
        if (a.control.size() != a.rates.size() || b.control.size() != b.rates.size() || a.threads == b.threads) return;
        std::vector<double> ca, cs;
        for (std::size_t k = 0; k < a.control.size(); ++k) {
            ca.push_back(b.control[k].arithmetic / a.control[k].arithmetic);
            cs.push_back(b.control[k].stream / a.control[k].stream);
        }
        const auto [alo, ahi] = std::minmax_element(ca.begin(), ca.end());
        const auto [slo, shi] = std::minmax_element(cs.begin(), cs.end());
        std::printf("%zu particles, the controls after each round: arithmetic %.2fx (%.2f-%.2f), stream %.2fx (%.2f-%.2f)\n",
                    a.n, median(ca), *alo, *ahi, median(cs), *slo, *shi);
    };
    const std::size_t nt = threadList.size(), ns = scaleList.size();
    for (std::size_t g = 0; g < runs.size(); g += nt) {
        if (nt > 1) {
            const std::string what = fmt::format("{} threads over {}{}", runs[g + nt - 1].threads, runs[g].threads,
                                                 ns > 1 ? fmt::format(" (domain x{})", runs[g].scale) : "");
            ratio(runs[g], runs[g + nt - 1], what.c_str());
        }
    }
    for (std::size_t g = 0; g < runs.size(); g += nt * ns)
        for (std::size_t t = 0; ns > 1 && t < nt; ++t) {
            const Run& a = runs[g + t];
            const Run& b = runs[g + (ns - 1) * nt + t];
            const std::string what = fmt::format("domain x{} over x{}{}", b.scale, a.scale,
                                                 nt > 1 ? fmt::format(" ({} thread{})", a.threads, a.threads > 1 ? "s" : "") : "");
            ratio(a, b, what.c_str());
        }
}
