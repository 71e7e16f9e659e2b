// The sphfx binary end to end: exit codes, what is (not) written, logs.
#include "image.h"
#include "particle_cache.h"
#include "preview_stage.h"
#include "progress.h"
#include "render.h"
#include "shot.h"
#include "solver.h"
#include "surface_io.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <signal.h>
#include <tuple>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

namespace fs = std::filesystem;

namespace {
struct CmdResult {
    int code;
    std::string out;
};
struct Timed {
    CmdResult r;
    double seconds;
};
/// `env` is prepended to the command (VAR=value ..., or a prlimit).
Timed timedRun(const std::string& env, const std::string& args) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::string cmd = env + " " + std::string(SPHFX_BINARY) + " " + args + " 2>&1";
    FILE* p = ::popen(cmd.c_str(), "r");
    std::string out;
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
    const int st = ::pclose(p);
    return {{WIFEXITED(st) ? WEXITSTATUS(st) : -1, out},
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
}
CmdResult run(const std::string& args) { return timedRun("", args).r; }

/// A fresh folder with `yaml` as its shot.yaml.
fs::path writeShot(const std::string& name, const std::string& yaml) {
    const fs::path dir = fs::temp_directory_path() / ("sphfx_cli_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    std::ofstream(dir / "shot.yaml") << yaml;
    return dir;
}
/// The simulation log's records in order (the run record first).
std::vector<nlohmann::json> simLog(const fs::path& dir) {
    std::ifstream log(dir / "out/logs/sim.jsonl");
    std::vector<nlohmann::json> records;
    for (std::string l; std::getline(log, l);) records.push_back(nlohmann::json::parse(l));
    return records;
}
fs::path makeShot(const std::string& name, const std::string& extra = "", const std::string& frames = "1-3") {
    return writeShot(name, "frames: " + frames + R"(
fps: 60
output: out
domain: {min: [0, 0, 0], max: [0.1, 0.1, 0.02]}
particle_spacing: 0.005
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 200
    sources:
      - box: {min: [0, 0, 0], max: [0.04, 0.06, 0.02]}
)" + extra);
}
/// A tmpfs of `kib` KiB mounted on `dir` (created); false where mounting
/// needs root or is refused (the disk-full tests skip).
bool mountTmpfs(const fs::path& dir, int kib) {
    fs::create_directories(dir);
    const std::string size = "size=" + std::to_string(kib) + "k";
    return ::geteuid() == 0 && ::mount("tmpfs", dir.c_str(), "tmpfs", 0, size.c_str()) == 0;
}
/// status's "done" column for frames 1..n: "done    20 [1-20]", "done     1 [1]".
std::string doneFirst(const std::string& stage, int n) {
    const std::string c = std::to_string(n);
    return fmt::format("{:<9}done {:>5} {}", stage, n, n == 1 ? "[1]" : "[1-" + c + "]");
}
std::size_t lines(const fs::path& f) {
    std::ifstream in(f);
    std::size_t n = 0;
    for (std::string l; std::getline(in, l);) ++n;
    return n;
}
} // namespace

TEST(Cli, HelpAndVersion) {
    EXPECT_EQ(run("--version").code, 0);
    EXPECT_NE(run("--version").out.find("sphfx 0."), std::string::npos);
    const CmdResult h = run("--help");
    EXPECT_EQ(h.code, 0);
    EXPECT_NE(h.out.find("sim"), std::string::npos);
    EXPECT_NE(h.out.find("check"), std::string::npos);
    EXPECT_EQ(run("frobnicate").code, 2);
}

// A DFSPH solve that stops at its iteration limit leaves the frame more
// compressed than the shot asked: counted in each frame's record, and said
// once at the end of the run, naming the shot, the key and the frames.
TEST(Cli, SolvesStoppedAtTheirIterationLimitAreWarnedNamingTheKey) {
    const fs::path d = writeShot("unconverged", R"(frames: 1-3
fps: 60
output: out
domain: {min: [0, 0, 0], max: [0.1, 0.1, 0.02]}
particle_spacing: 0.005
solver: {method: dfsph}
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    sources:
      - box: {min: [0, 0, 0], max: [0.04, 0.06, 0.02]}
)");
    const std::string shot = (d / "shot.yaml").string();
    const CmdResult ok = run("sim " + shot);
    EXPECT_EQ(ok.code, 0) << ok.out;
    EXPECT_EQ(ok.out.find("iterations before reaching"), std::string::npos) << ok.out;
    const CmdResult r = run("sim " + shot + " --set solver.max_density_iterations=1");
    EXPECT_EQ(r.code, 0) << r.out;
    const std::string want = "warning: " + shot + ": solver.max_density_iterations: ";
    EXPECT_NE(r.out.find(want), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("stopped at the limit of 1 iterations before reaching their tolerance, in frame(s) 2-3"),
              std::string::npos)
        << r.out;
    long stopped = 0;
    for (const auto& rec : simLog(d))
        if (rec.value("type", "") == "frame" && rec.contains("density_solve"))
            stopped += rec["density_solve"].value("unconverged", 0L);
    EXPECT_GT(stopped, 0);
    fs::remove_all(d);
}

TEST(Cli, ParticlesAnEmitterCouldNotAddAreWarnedNamingItsLine) {
    // The disc sits in the pool: fluid fills every place it would emit on.
    const fs::path d = makeShot("blocked", R"(    emitters:
      - {shape: disc, center: [0.02, 0.03, 0.01], normal: [1, 0, 0], radius: 0.005, velocity: [1, 0, 0], rate: 1000}
)");
    const std::string shot = (d / "shot.yaml").string();
    const CmdResult r = run("sim " + shot);
    EXPECT_EQ(r.code, 0) << r.out;
    const std::string want = "warning: " + shot + ":14:9: fluids[0].emitters[0]: 33 particles not emitted in frame(s) 2-3";
    EXPECT_NE(r.out.find(want), std::string::npos) << r.out;
    uint64_t blocked = 0, emitted = 0;
    for (const auto& rec : simLog(d))
        if (rec.value("type", "") == "frame") {
            blocked += rec.value("blocked_in_fluid", uint64_t(0));
            emitted += rec.value("emitted", uint64_t(0));
        }
    EXPECT_EQ(blocked, 33u);  // 1000/s over 1/30 s
    EXPECT_EQ(emitted, 0u);
    fs::remove_all(d);
}

TEST(Cli, SimWritesOneCachePerFrameAndALogLine) {
    const fs::path d = makeShot("sim");
    const CmdResult r = run("sim " + (d / "shot.yaml").string() + " --threads 2");
    ASSERT_EQ(r.code, 0) << r.out;
    for (const char* f : {"out/cache/particles.0001.vdb", "out/cache/particles.0002.vdb", "out/cache/particles.0003.vdb"})
        EXPECT_TRUE(fs::exists(d / f)) << f;
    EXPECT_EQ(lines(d / "out/logs/sim.jsonl"), 4u);  // shot header + 3 frames
    std::ifstream log(d / "out/logs/sim.jsonl");
    std::string all((std::istreambuf_iterator<char>(log)), {});
    for (const char* key : {"\"substeps\"", "\"dt_min\"", "\"dt_max\"", "\"max_density_error\"", "\"max_speed\"",
                            "\"seconds\"", "\"particles\"", "\"average_compression\""})
        EXPECT_NE(all.find(key), std::string::npos) << key;
    // The average compression (mean of max(rho/rho0 - 1, 0)) is never
    // negative and never above the largest rho/rho0 - 1 (the old mean of
    // |rho/rho0 - 1| could be: the free surface counted as error).
    std::istringstream frames(all);
    int frameRecords = 0;
    for (std::string line; std::getline(frames, line);) {
        const auto j = nlohmann::json::parse(line);
        if (j["type"] != "frame") continue;
        ++frameRecords;
        const double avg = j["average_compression"], mx = j["max_density_error"];
        EXPECT_GE(avg, 0.0);
        EXPECT_LE(avg, std::max(mx, 0.0));
        // the stage's peak resident memory so far: a process holds at least a few MiB
        EXPECT_GT(j["peak_rss_mib"].get<double>(), 1.0);
        EXPECT_LT(j["peak_rss_mib"].get<double>(), 4096.0);
    }
    EXPECT_EQ(frameRecords, 3);
    EXPECT_NE(r.out.find("peak RSS"), std::string::npos) << r.out;
    // no temporary files left next to the caches
    for (const auto& e : fs::directory_iterator(d / "out/cache"))
        EXPECT_EQ(e.path().filename().string().rfind(".", 0), std::string::npos) << e.path();
    fs::remove_all(d);
}

// Where the kernel gives huge pages only on request (THP `madvise`), sphfx
// runs itself again with glibc's malloc asking for them (huge_pages.h); the
// logs say which paging a run had, and SPHFX_HUGE_PAGES=0 turns it off.
TEST(Cli, MallocAsksForHugePagesWhereTheKernelWantsToBeAsked) {
    std::string mode;
    {
        std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
        std::string s;
        std::getline(in, s);
        const auto a = s.find('['), b = s.find(']');
        if (a != std::string::npos && b != std::string::npos) mode = s.substr(a + 1, b - a - 1);
    }
#if defined(__SANITIZE_ADDRESS__)
    const std::string expected = "off";  // the sanitizers' allocator, not glibc's
#else
    const std::string expected = mode == "always" ? "kernel" : mode == "madvise" ? "malloc" : "off";
#endif
    const fs::path d = makeShot("hugepages", "", "1-2");
    auto paging = [&](const std::string& env) {
        fs::remove_all(d / "out");
        const Timed t = timedRun("env -u GLIBC_TUNABLES " + env, "sim " + (d / "shot.yaml").string() + " --quiet");
        EXPECT_EQ(t.r.code, 0) << t.r.out;
        std::ifstream log(d / "out/logs/sim.jsonl");
        std::string first;
        std::getline(log, first);
        const auto j = nlohmann::json::parse(first);
        EXPECT_EQ(lines(d / "out/logs/sim.jsonl"), 3u);  // the run record and both frames: same arguments
        return j.value("huge_pages", std::string("missing"));
    };
    EXPECT_EQ(paging(""), expected);
    EXPECT_EQ(paging("SPHFX_HUGE_PAGES=0"), expected == "malloc" ? "off" : expected);
    fs::remove_all(d);
}

TEST(Cli, ALongFrameShowsProgressWithinIt) {
    // Frames of millions of particles take minutes: the log gets lines within
    // a frame (every SPHFX_PROGRESS_SECONDS; 0 here: after every substep).
    const fs::path d = makeShot("within", "", "1-2");
    const Timed t = timedRun("SPHFX_PROGRESS_SECONDS=0", "sim " + (d / "shot.yaml").string() + " --threads 1");
    ASSERT_EQ(t.r.code, 0) << t.r.out;
    std::istringstream out(t.r.out);
    int within = 0;
    double lastPercent = -1;
    bool rising = true;
    bool firstFrameLine = false;
    for (std::string line; std::getline(out, line);) {
        // frame 1 is the initial state (no substep): not the pace of the
        // frames after it, so no ETA yet (it printed one from a frame that
        // took only its write; the 10M shot's read 0:57 with 9 min left)
        if (line.find("1/2 frame 1 | 0 substeps") != std::string::npos) {
            firstFrameLine = true;
            EXPECT_NE(line.find("ETA --:--"), std::string::npos) << line;
        }
        const auto at = line.find("% of the next) frame 2 | substep ");
        if (at == std::string::npos) continue;
        ++within;
        const double percent = std::stod(line.substr(line.rfind('(', at) + 1));
        rising = rising && percent >= lastPercent;
        lastPercent = percent;
        EXPECT_NE(line.find("ETA"), std::string::npos) << line;
    }
    // one line per substep of frame 2 (1/60 s: tens of substeps), up to 100 %
    EXPECT_GT(within, 10) << t.r.out;
    EXPECT_TRUE(rising) << t.r.out;
    EXPECT_EQ(lastPercent, 100.0) << t.r.out;
    EXPECT_TRUE(firstFrameLine) << t.r.out;
    // without the variable a frame this short prints none
    const CmdResult quiet = run("sim " + (d / "shot.yaml").string() + " --threads 1 --force");
    ASSERT_EQ(quiet.code, 0) << quiet.out;
    EXPECT_EQ(quiet.out.find("of the next"), std::string::npos) << quiet.out;
    fs::remove_all(d);
}

TEST(Cli, ProgressCountsTheFramesLeftToDoAndEndsWithNoTimeLeft) {
    // A run resumed from a checkpoint, a stage re-run over frames partly done,
    // and requested frames that need earlier ones simulated first: each line
    // counts the work this run does, and the last one leaves no time. (Resumed
    // from frame 22 of 49 the sim stage ended at "27/49 frame 49 ... ETA 0:11".)
    const fs::path d = makeShot("progress_left", "", "1-6");
    const std::string shot = (d / "shot.yaml").string();
    auto lastLine = [](const std::string& out, const std::string& stage) {
        std::string last;
        std::istringstream in(out);
        for (std::string l; std::getline(in, l);)
            if (l.rfind("[" + stage + "] ", 0) == 0 && l.find(" frame ") != std::string::npos) last = l;
        return last;
    };
    ASSERT_EQ(run("run " + shot + " --frames 1-3").code, 0);
    const CmdResult sim = run("sim " + shot);  // resumes from frame 3's checkpoint
    ASSERT_EQ(sim.code, 0) << sim.out;
    EXPECT_NE(sim.out.find("[sim] 1/3 frame 4 |"), std::string::npos) << sim.out;
    EXPECT_NE(lastLine(sim.out, "sim").find("3/3 frame 6 |"), std::string::npos) << sim.out;
    EXPECT_NE(lastLine(sim.out, "sim").find("ETA 0:00"), std::string::npos) << sim.out;
    const CmdResult surface = run("surface " + shot);  // frames 1-3 surfaced already
    ASSERT_EQ(surface.code, 0) << surface.out;
    EXPECT_NE(lastLine(surface.out, "surface").find("3/3 frame 6 |"), std::string::npos) << surface.out;
    EXPECT_NE(lastLine(surface.out, "surface").find("ETA 0:00"), std::string::npos) << surface.out;
    const CmdResult preview = run("preview " + shot + " --frames 1-2");
    ASSERT_EQ(preview.code, 0) << preview.out;
    const CmdResult previewAll = run("preview " + shot);
    ASSERT_EQ(previewAll.code, 0) << previewAll.out;
    EXPECT_NE(lastLine(previewAll.out, "preview").find("4/4 frame 6 |"), std::string::npos) << previewAll.out;
    EXPECT_NE(lastLine(previewAll.out, "preview").find("ETA 0:00"), std::string::npos) << previewAll.out;
    // Frames 5-6 of a fresh output: frames 1-4 are simulated on the way and counted.
    fs::remove_all(d / "out");
    const CmdResult later = run("sim " + shot + " --frames 5-6");
    ASSERT_EQ(later.code, 0) << later.out;
    EXPECT_NE(later.out.find("[sim] 4/6 frame 4 |"), std::string::npos) << later.out;
    EXPECT_NE(later.out.find("not requested"), std::string::npos) << later.out;
    EXPECT_NE(lastLine(later.out, "sim").find("6/6 frame 6 |"), std::string::npos) << later.out;
    EXPECT_NE(lastLine(later.out, "sim").find("ETA 0:00"), std::string::npos) << later.out;
    EXPECT_FALSE(fs::exists(d / "out/cache/particles.0004.vdb"));
    fs::remove_all(d);
}

TEST(Progress, TheEtaLeavesOutTheInitialFramesWrite) {
    // The 10M shot's sim stage: frame 1 (the initial state) written in 3 s,
    // then 11 % of frame 2 after 33 s in all, 3 frames: ~515 s are left.
    // Counted as a frame done, the initial state made it 56 s.
    EXPECT_NEAR(sphfx::etaSeconds(33, 1.11, 3, 1, 3), 30 / 0.11 * 1.89, 1e-9);
    EXPECT_NEAR(sphfx::etaSeconds(33, 1.11, 3, 0, 0), 33 / 1.11 * 1.89, 1e-9);  // every item paced: as before
    EXPECT_LT(sphfx::etaSeconds(3, 1, 3, 1, 3), 0);  // nothing paced done yet: unknown ("--:--")
    EXPECT_EQ(sphfx::formatDuration(sphfx::etaSeconds(3, 1, 3, 1, 3)), "--:--");
    EXPECT_EQ(sphfx::etaSeconds(100, 3, 3, 1, 3), 0);  // all done
}

TEST(Cli, FramesSubsetAndSetOverride) {
    const fs::path d = makeShot("subset");
    const CmdResult r = run("sim " + (d / "shot.yaml").string() + " --frames 2-3 --set particle_spacing=0.01 -q");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_FALSE(fs::exists(d / "out/cache/particles.0001.vdb"));
    EXPECT_TRUE(fs::exists(d / "out/cache/particles.0003.vdb"));
    EXPECT_EQ(run("sim " + (d / "shot.yaml").string() + " --frames 7").code, 2);  // not in the shot
    const CmdResult none = run("sim " + (d / "shot.yaml").string() + " --frames 7");
    EXPECT_NE(none.out.find("frame 7 is not in the shot's range 1-3 (" + (d / "shot.yaml").string() +
                            "); none of its frames is in 7-7"), std::string::npos) << none.out;
    // A shot of every second frame asked for a plain range: its frames there are named.
    const CmdResult stepped = run("sim " + (d / "shot.yaml").string() + " --set frames=1-9x2 --frames 1-5");
    EXPECT_EQ(stepped.code, 2);
    EXPECT_NE(stepped.out.find("frame 2 is not in the shot's range 1-9x2"), std::string::npos) << stepped.out;
    EXPECT_NE(stepped.out.find("; its frames in 1-5 are 1,3,5"), std::string::npos) << stepped.out;
    EXPECT_EQ(run("sim " + (d / "shot.yaml").string() + " --frames 3-1").code, 2);
    fs::remove_all(d);
}

TEST(Cli, BadShotExitsTwoNamesTheLineAndWritesNothing) {
    const fs::path d = makeShot("bad", "solver: {cfll: 0.2}\n");
    const CmdResult r = run("sim " + (d / "shot.yaml").string());
    EXPECT_EQ(r.code, 2);
    EXPECT_NE(r.out.find("shot.yaml:13:10: solver.cfll: unknown key"), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(d / "out"));
    const CmdResult s = run("sim " + (d / "shot.yaml").string().substr(0, 5) + "/missing.yaml");
    EXPECT_EQ(s.code, 2);
    const CmdResult t = run("sim " + makeShot("bad2").string() + "/shot.yaml --set fluids.water.rest_density=-5");
    EXPECT_EQ(t.code, 2);
    EXPECT_NE(t.out.find("--set fluids.water.rest_density=-5"), std::string::npos) << t.out;
    fs::remove_all(d);
}

TEST(Cli, CheckPrintsResolvedParameters) {
    const fs::path d = makeShot("check");
    const CmdResult r = run("check " + (d / "shot.yaml").string());
    ASSERT_EQ(r.code, 0) << r.out;
    // 8 x 12 x 4 lattice
    EXPECT_NE(r.out.find("particles       384"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("kernel radius   0.01 m"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("memory"), std::string::npos);
    EXPECT_NE(r.out.find("mass"), std::string::npos);
    EXPECT_FALSE(fs::exists(d / "out"));
    fs::remove_all(d);
}

// check says where each emitter's particles start: the shipped pour's disc
// on its lattice (49 points at 2 cm in an 8 cm disc; 2,500/s at 1 m/s puts
// a point's particles 0.98 spacings apart), a box on random points.
TEST(Cli, CheckSaysWhereEachEmittersParticlesStart) {
    const std::string shot = (fs::path(SPHFX_CONFIGS_DIR) / "pour_torus.yaml").string();
    const CmdResult r = run("check " + shot);
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("emitter 0     disc on a lattice of 49 points: a point's particles 0.98 spacings apart"),
              std::string::npos)
        << r.out;
    const CmdResult z = run("check " + shot + " --set fluids.water.emitters.0.rate=0");  // (was "inf spacings")
    ASSERT_EQ(z.code, 0) << z.out;
    EXPECT_NE(z.out.find("emitter 0     emits nothing (rate 0)"), std::string::npos) << z.out;
    const fs::path d = fs::temp_directory_path() / ("sphfx_cli_boxemit_" + std::to_string(::getpid()));
    fs::create_directories(d);
    std::ofstream(d / "shot.yaml") << R"(frames: 1-2
output: out
particle_spacing: 0.01
domain: {min: [0, 0, 0], max: [0.2, 0.2, 0.2]}
solver: {method: dfsph}
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    emitters:
      - {shape: box, box: {min: [0.05, 0.15, 0.05], max: [0.15, 0.18, 0.15]}, rate: 1000, velocity: [0, -1, 0]}
)";
    const CmdResult b = run("check " + (d / "shot.yaml").string());
    ASSERT_EQ(b.code, 0) << b.out;
    EXPECT_NE(b.out.find("emitter 0     box on random points: pairs can start closer than the spacing"),
              std::string::npos)
        << b.out;
    fs::remove_all(d);
}

// The incompressible solver chosen on the command line for a WCSPH shot:
// check names it and its stopping rule, drops the stiffness with a warning,
// estimates its step from the column's height (sqrt(g H), not the sound
// speed); sim runs it; a stiffness given with --set under dfsph is exit 2.
TEST(Cli, DfsphChosenWithSetOnAWcsphShot) {
    const fs::path d = makeShot("dfsph");
    const std::string shot = (d / "shot.yaml").string();
    const CmdResult c = run("check " + shot + " --set solver.method=dfsph");
    ASSERT_EQ(c.code, 0) << c.out;
    EXPECT_NE(c.out.find("solver          dfsph: density solve to 0.05 % average compression"), std::string::npos)
        << c.out;
    EXPECT_NE(c.out.find("fluids[0].stiffness (line 10) is not used: it applies only to solver.method=wcsph"),
              std::string::npos)
        << c.out;
    EXPECT_EQ(c.out.find("sound speed"), std::string::npos) << c.out;
    // h = 0.01, column 0.06 m: cfl 0.1 h / sqrt(9.81 x 0.06) = 1.3 ms
    EXPECT_NE(c.out.find("time step       ~0.001303 s"), std::string::npos) << c.out;
    const CmdResult r = run("sim " + shot + " --set solver.method=dfsph -q");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_TRUE(fs::exists(d / "out/cache/particles.0003.vdb"));
    const CmdResult bad = run("check " + shot + " --set solver.method=dfsph --set fluids.water.stiffness=300");
    EXPECT_EQ(bad.code, 2) << bad.out;
    EXPECT_NE(bad.out.find("fluids[0].stiffness: applies only to solver.method: wcsph (the shot's solver.method is "
                           "dfsph)"),
              std::string::npos)
        << bad.out;
    fs::remove_all(d);
}

// Two boxes sharing half their sites: check and sim count their union
// (sources.h) and name the overlapping source; before 0.3.0 check said 768
// and the run put two particles on each of the 192 shared sites.
TEST(Cli, OverlappingSourcesAreCountedOnceByCheckAndSim) {
    const fs::path d = makeShot("overlap", "      - box: {min: [0.02, 0, 0], max: [0.06, 0.06, 0.02]}\n");
    const std::string shot = (d / "shot.yaml").string();
    const CmdResult c = run("check " + shot);
    ASSERT_EQ(c.code, 0) << c.out;
    EXPECT_NE(c.out.find("particles       576\n"), std::string::npos) << c.out;
    EXPECT_NE(c.out.find("box source 2 ([0.02, 0, 0] to [0.06, 0.06, 0.02]): 192 of its 384 particles left out"),
              std::string::npos)
        << c.out;
    const CmdResult r = run("sim " + shot + " -q");
    ASSERT_EQ(r.code, 0) << r.out;
    const auto j = simLog(d).at(0);
    EXPECT_EQ(j["particles"], 576);
    EXPECT_EQ(j["source_overlaps"].size(), 1u);
    fs::remove_all(d);
}

// Fluid filled inside a collider is removed when the run starts; check
// said 384 particles (the fill) where the run started with 288, and named
// no collider.
TEST(Cli, CheckCountsTheFluidAColliderRemovesAtTheStartAndNamesIt) {
    const fs::path d = makeShot("inside", "colliders:\n  - name: block\n    mesh: block.obj\n");
    // a box x 0.02-0.05, y -0.01-0.03, z -0.01-0.03: 4 x 6 x 4 of the fill's sites
    // (each 2.5 mm from a face), outward faces
    std::ofstream(d / "block.obj") << R"(v 0.02 -0.01 -0.01
v 0.05 -0.01 -0.01
v 0.05 0.03 -0.01
v 0.02 0.03 -0.01
v 0.02 -0.01 0.03
v 0.05 -0.01 0.03
v 0.05 0.03 0.03
v 0.02 0.03 0.03
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 4 8 7
f 4 7 3
f 1 5 8
f 1 8 4
f 2 3 7
f 2 7 6
)";
    const std::string shot = (d / "shot.yaml").string();
    const CmdResult c = run("check " + shot);
    ASSERT_EQ(c.code, 0) << c.out;
    EXPECT_NE(c.out.find("particles       288 (384 filled, 96 inside colliders removed)\n"), std::string::npos) << c.out;
    EXPECT_NE(c.out.find("collider 'block': 96 of the 384 particles the sources fill (25.0 %) start inside it"),
              std::string::npos)
        << c.out;
    const CmdResult r = run("sim " + shot + " -q --frames 1");
    ASSERT_EQ(r.code, 0) << r.out;
    const std::vector<nlohmann::json> log = simLog(d);
    ASSERT_EQ(log.size(), 2u);  // the run, frame 1
    EXPECT_EQ(log[0]["particles"], 288);
    const auto& j = log[1];
    EXPECT_EQ(j["particles"], 288);
    EXPECT_EQ(j["removed_inside_collider"], 96);
    fs::remove_all(d);
}

TEST(Cli, FailedFrameExitsThreeAndKeepsEarlierFrames) {
    const fs::path d = makeShot("fail", "solver: {max_substeps: 3}\n");
    const CmdResult r = run("sim " + (d / "shot.yaml").string());
    EXPECT_EQ(r.code, 3) << r.out;
    EXPECT_NE(r.out.find("frame 2"), std::string::npos) << r.out;
    EXPECT_TRUE(fs::exists(d / "out/cache/particles.0001.vdb"));   // the initial state
    EXPECT_FALSE(fs::exists(d / "out/cache/particles.0002.vdb"));  // never half-written
    const CmdResult st = run("status " + (d / "shot.yaml").string());
    EXPECT_NE(st.out.find("failed     1 [2]"), std::string::npos) << st.out;
    fs::remove_all(d);
}

TEST(Cli, SurfaceWritesMeshAndVolumePerFrame) {
    const fs::path d = makeShot("surf", "surface: {voxel_size: 0.0025}\n");
    ASSERT_EQ(run("sim " + (d / "shot.yaml").string() + " -q").code, 0);
    const CmdResult r = run("surface " + (d / "shot.yaml").string() + " --frames 1,3 -q");
    ASSERT_EQ(r.code, 0) << r.out;
    for (const char* f : {"out/surface/surface.0001.obj", "out/surface/surface.0001.vdb", "out/surface/surface.0003.obj",
                          "out/surface/surface.0003.vdb"})
        EXPECT_TRUE(fs::exists(d / f)) << f;
    EXPECT_FALSE(fs::exists(d / "out/surface/surface.0002.obj"));
    // a frame without a cache: exit 3, named
    fs::remove(d / "out/cache/particles.0002.vdb");
    const CmdResult m = run("surface " + (d / "shot.yaml").string() + " --frames 2 -q");
    EXPECT_EQ(m.code, 3);
    EXPECT_NE(m.out.find("frame 2"), std::string::npos) << m.out;
    fs::remove_all(d);
}

TEST(Cli, RunStatusAndAChangedIsoResurfacesWithoutResimulating) {
    const fs::path d = makeShot("run", "surface: {voxel_size: 0.0025}\n");
    const std::string shot = (d / "shot.yaml").string();
    CmdResult st = run("status " + shot);
    EXPECT_NE(st.out.find("sim      done     0 []  stale     0 []  missing     3 [1-3]  failed     0 []"), std::string::npos) << st.out;
    ASSERT_EQ(run("run " + shot + " -q").code, 0);
    st = run("status " + shot + " --json");
    EXPECT_NE(st.out.find("\"done\": \"1-3\""), std::string::npos) << st.out;
    const auto simTime = fs::last_write_time(d / "out/cache/particles.0002.vdb");
    const auto meshTime = fs::last_write_time(d / "out/surface/surface.0002.obj");
    // nothing to do: nothing rewritten
    ASSERT_EQ(run("run " + shot + " -q").code, 0);
    EXPECT_EQ(fs::last_write_time(d / "out/surface/surface.0002.obj"), meshTime);
    // a new iso: surfaces again, the caches stay
    const CmdResult r = run("run " + shot + " --set surface.iso=0.5");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("all 3 frame(s) up to date"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("surface: 3 frame(s) written"), std::string::npos) << r.out;
    EXPECT_EQ(fs::last_write_time(d / "out/cache/particles.0002.vdb"), simTime);
    // status with the old iso now reports the surfaces stale
    st = run("status " + shot);
    EXPECT_NE(st.out.find("surface  done     0 []  stale     3 [1-3]"), std::string::npos) << st.out;
    fs::remove_all(d);
}

TEST(Cli, PreviewDrawsEveryFrameSkipsThemAndRedrawsFromTheSurface) {
    const fs::path d = makeShot("preview", "preview: {resolution: [320, 180]}\nsurface: {voxel_size: 0.0025}\n");
    const std::string shot = (d / "shot.yaml").string();
    CmdResult r = run("preview " + shot + " -q");
    EXPECT_EQ(r.code, 3) << r.out;  // nothing simulated yet: say what to run
    EXPECT_NE(r.out.find("frame 1: nothing to preview"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("sphfx sim"), std::string::npos) << r.out;
    ASSERT_EQ(run("sim " + shot + " -q").code, 0);
    r = run("preview " + shot + " --no-movie");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("preview: 3 frame(s) written, 0 up to date"), std::string::npos) << r.out;
    // where the camera sees the block of water at rest (frame 1), the image
    // shows the slowest colour of the ramp (blue); the sky above is grey
    const sphfx::Shot s = sphfx::loadShot(shot);
    sphfx::Rasterizer view(320, 180, sphfx::previewCamera(s));
    float sx, sy, depth;
    ASSERT_TRUE(view.project({0.02f, 0.03f, 0.02f}, sx, sy, depth));  // the block's face towards the camera
    for (int f = 1; f <= 3; ++f) {
        const sphfx::Image img = sphfx::readPng(d / ("out/preview/preview.000" + std::to_string(f) + ".png"));
        ASSERT_EQ(img.width, 320);
        ASSERT_EQ(img.height, 180);
        const sphfx::Rgb water = img.at(int(sx), int(sy)), sky = img.at(160, 40);
        EXPECT_GT(int(water[2]) - int(water[0]), 60) << "frame " << f << " at " << sx << ", " << sy;
        EXPECT_LT(std::abs(int(sky[2]) - int(sky[0])), 30) << "frame " << f;
    }
    const sphfx::Image sheet = sphfx::readPng(d / "out/preview/contact_sheet.png");
    EXPECT_EQ(sheet.width, 3 * 320 + 4 * 4);  // three tiles and four gaps
    EXPECT_EQ(sheet.height, 180 + 2 * 4);
    std::ifstream log(d / "out/logs/preview.jsonl");
    int records = 0;
    for (std::string l; std::getline(log, l);) {
        const auto j = nlohmann::json::parse(l);
        if (j["type"] != "frame") continue;
        ++records;
        EXPECT_EQ(j["source"], "particles");
        EXPECT_GT(j["seconds"]["render"].get<double>(), 0);
    }
    EXPECT_EQ(records, 3);
    EXPECT_NE(run("preview " + shot + " --no-movie").out.find("0 frame(s) written, 3 up to date"), std::string::npos);
    EXPECT_NE(run("status " + shot).out.find("preview  done     3 [1-3]"), std::string::npos);
    // surfaced frames are drawn from their surface instead
    ASSERT_EQ(run("surface " + shot + " -q").code, 0);
    EXPECT_NE(run("status " + shot).out.find("preview  done     0 []  stale     3 [1-3]"), std::string::npos);
    r = run("preview " + shot + " --no-movie");
    EXPECT_NE(r.out.find("preview: 3 frame(s) written"), std::string::npos) << r.out;
    std::ifstream manifest(d / "out/.sphfx/preview/frame.0002.json");
    EXPECT_EQ(nlohmann::json::parse(manifest)["source"], "surface");
    // a preview key redraws, and only the previews
    r = run("run " + shot + " --set preview.camera.fov=60");
    EXPECT_NE(r.out.find("surface: 0 frame(s) written, 3 up to date"), std::string::npos) << r.out;
    r = run("preview " + shot + " --no-movie --set preview.camera.fov=60");
    EXPECT_NE(r.out.find("preview: 3 frame(s) written"), std::string::npos) << r.out;
    // check shows where the camera is
    r = run("check " + shot);
    EXPECT_NE(r.out.find("preview         320x180, camera at ("), std::string::npos) << r.out;
    // bad preview keys are shot errors
    r = run("check " + shot + " --set preview.resolution=[321,180]");
    EXPECT_EQ(r.code, 2);
    EXPECT_NE(r.out.find("preview.resolution: out of range (got 321, expected an even number"), std::string::npos) << r.out;
    r = run("check " + shot + " --set outputs.preview=p.####.jpg");
    EXPECT_EQ(r.code, 2);
    EXPECT_NE(r.out.find("outputs.preview: previews are PNG images"), std::string::npos) << r.out;
    fs::remove_all(d);
}

// A splash in a large open domain: the default camera framed the 20 m
// domain and the 0.2 m ball of water was a dot of a few pixels. Now it
// frames what the shot puts in the domain (previewStage); a tank shot keeps
// the domain.
TEST(Cli, PreviewFramesTheFluidInALargeOpenDomain) {
    const fs::path d = writeShot("stage", R"(frames: 1-1
fps: 24
output: out
domain: {min: [-10, 0, -10], max: [10, 10, 10], open: [x-, x+, z-, z+]}
particle_spacing: 0.02
preview: {resolution: [320, 180]}
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 1000
    sources:
      - sphere: {center: [0, 1, 0], radius: 0.2}
)");
    const std::string shot = (d / "shot.yaml").string();
    const CmdResult c = run("check " + shot);
    EXPECT_NE(c.out.find("framed on the shot's stage [-0.5, 0, -0.5] to [0.5, 1.5, 0.5], not the whole domain"),
              std::string::npos)
        << c.out;
    ASSERT_EQ(run("sim " + shot + " -q").code, 0);
    ASSERT_EQ(run("preview " + shot + " -q --no-movie").code, 0);
    const sphfx::Shot s = sphfx::loadShot(shot);
    const sphfx::Box3 stage = sphfx::previewStage(s);
    EXPECT_TRUE(sphfx::stagedInDomain(s, stage));
    EXPECT_FLOAT_EQ(stage.min[1], 0.f);  // down to the floor the ball falls to
    // red at the free fall over the stage's 1.5 m, not the domain's 10 m
    EXPECT_NEAR(s.preview.speedMax, std::sqrt(2 * 9.81 * 1.5), 1e-3);
    sphfx::Rasterizer view(320, 180, sphfx::previewCamera(s));
    float cx, cy, tx, ty, depth;
    ASSERT_TRUE(view.project({0.f, 1.f, 0.f}, cx, cy, depth));
    ASSERT_TRUE(view.project({0.f, 1.2f, 0.f}, tx, ty, depth));
    EXPECT_GT(2 * std::hypot(tx - cx, ty - cy), 0.1 * 180) << "the ball's diameter in pixels (a tenth of the image at least)";
    const sphfx::Image img = sphfx::readPng(d / "out/preview/preview.0001.png");
    const sphfx::Rgb water = img.at(int(cx), int(cy));
    EXPECT_GT(int(water[2]) - int(water[0]), 60) << "at " << cx << ", " << cy;
    // a tank the fluid fills a part of keeps the domain's framing
    const fs::path tank = makeShot("stage_tank");
    const sphfx::Shot ts = sphfx::loadShot((tank / "shot.yaml").string());
    EXPECT_FALSE(sphfx::stagedInDomain(ts, sphfx::previewStage(ts)));
    fs::remove_all(tank);
    fs::remove_all(d);
}

// Oil and water: a mesh and a volume per fluid (a renderer shades them
// apart; one surface of both had no interface between them), named with the
// fluid before the frame number; the preview draws each in its colour.
TEST(Cli, SeveralFluidsAreSurfacedOneMeshPerFluid) {
    const fs::path d = writeShot("fluids", R"(frames: 1-2
fps: 60
output: out
domain: {min: [0, 0, 0], max: [0.1, 0.1, 0.02]}
particle_spacing: 0.005
preview: {resolution: [320, 180]}
surface: {voxel_size: 0.0025}
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 200
    sources:
      - box: {min: [0, 0, 0], max: [0.04, 0.06, 0.02]}
  - name: oil
    rest_density: 800
    viscosity: 0.05
    stiffness: 200
    sources:
      - box: {min: [0.06, 0, 0], max: [0.1, 0.06, 0.02]}
)");
    const std::string shot = (d / "shot.yaml").string();
    const CmdResult c = run("check " + shot);
    EXPECT_NE(c.out.find("out/surface/surface.oil.0001.obj / " + (d / "out/surface/surface.oil.0001.vdb").string() +
                         " (fluid 'oil')"),
              std::string::npos)
        << c.out;
    ASSERT_EQ(run("run " + shot + " -q").code, 0);
    for (const char* name : {"water", "oil"})
        for (const char* ext : {"obj", "vdb"})
            for (int f : {1, 2})
                EXPECT_TRUE(fs::exists(d / fmt::format("out/surface/surface.{}.000{}.{}", name, f, ext))) << name << f << ext;
    EXPECT_FALSE(fs::exists(d / "out/surface/surface.0001.obj"));
    // frame 1 (the initial state): each mesh around its own block only
    // (water x < 0.04, oil x > 0.06; the gap's middle at 0.05)
    for (const auto& [name, waterSide] : {std::tuple{"water", true}, std::tuple{"oil", false}}) {
        std::ifstream obj(d / fmt::format("out/surface/surface.{}.0001.obj", name));
        int vertices = 0, across = 0;
        for (std::string l; std::getline(obj, l);)
            if (l.rfind("v ", 0) == 0) {
                ++vertices;
                const float x = std::stof(l.substr(2));
                across += (x < 0.05f) != waterSide;
            }
        EXPECT_GT(vertices, 100) << name;
        EXPECT_EQ(across, 0) << name << ": vertices on the other fluid's side";
    }
    std::ifstream log(d / "out/logs/surface.jsonl");
    int records = 0;
    for (std::string l; std::getline(log, l);) {
        const auto j = nlohmann::json::parse(l);
        if (j["type"] != "frame") continue;
        ++records;
        ASSERT_EQ(j["fluids"].size(), 2u);
        EXPECT_EQ(j["fluids"][0]["fluid"], "water");
        EXPECT_EQ(j["fluids"][0]["particles"], 384);
        EXPECT_EQ(j["fluids"][1]["particles"], 384);
    }
    EXPECT_EQ(records, 2);
    EXPECT_NE(run("status " + shot).out.find("surface  done     2 [1-2]"), std::string::npos);
    // the preview: each block in its fluid's colour
    ASSERT_EQ(run("preview " + shot + " -q --no-movie").code, 0);
    const sphfx::Shot s = sphfx::loadShot(shot);
    sphfx::Rasterizer view(320, 180, sphfx::previewCamera(s));
    const sphfx::Image img = sphfx::readPng(d / "out/preview/preview.0001.png");
    float sx, sy, depth;
    ASSERT_TRUE(view.project({0.02f, 0.03f, 0.02f}, sx, sy, depth));
    const sphfx::Rgb water = img.at(int(sx), int(sy));
    EXPECT_GT(int(water[2]) - int(water[0]), 60) << "water at " << sx << ", " << sy;
    ASSERT_TRUE(view.project({0.08f, 0.03f, 0.02f}, sx, sy, depth));
    const sphfx::Rgb oil = img.at(int(sx), int(sy));
    EXPECT_GT(int(oil[0]) - int(oil[2]), 60) << "oil at " << sx << ", " << sy;
    // one surface of both on request: surface.0001.obj, and the surfaces are stale until then
    EXPECT_NE(run("status " + shot + " --set surface.separate_fluids=false").out.find("surface  done     0 []"),
              std::string::npos);
    ASSERT_EQ(run("surface " + shot + " -q --set surface.separate_fluids=false").code, 0);
    EXPECT_TRUE(fs::exists(d / "out/surface/surface.0001.obj"));
    fs::remove_all(d);
}

TEST(Cli, PointCloudsArePlyPerFrameAndAddingThemLaterWritesOnlyThem) {
    const fs::path d = makeShot("points");
    const std::string shot = (d / "shot.yaml").string();
    ASSERT_EQ(run("run " + shot + " -q").code, 0);
    EXPECT_FALSE(fs::exists(d / "out/points"));  // none unless asked for
    // added to a surfaced shot: the surfaces stay, only the point clouds are written
    const std::string set = " --set outputs.points=points/p.####.ply";
    EXPECT_NE(run("status " + shot + set).out.find("surface  done     0 []"), std::string::npos);
    const CmdResult c = run("check " + shot + set);
    EXPECT_NE(c.out.find("points          " + (d / "out/points/p.0001.ply").string()), std::string::npos) << c.out;
    // the size check states: a fixed row per particle (384 particles, one fluid, no lifetime)
    EXPECT_NE(c.out.find("36 bytes a particle, 13.5 KiB a frame at the start, at most 40.5 KiB for the 3 frames"),
              std::string::npos)
        << c.out;
    ASSERT_EQ(run("surface " + shot + " -q" + set).code, 0);
    std::ifstream log(d / "out/logs/surface.jsonl");
    int pointsOnly = 0, surfaced = 0;
    for (std::string l; std::getline(log, l);) {
        const auto j = nlohmann::json::parse(l);
        if (j["type"] != "frame") continue;
        if (j.value("points_only", false)) ++pointsOnly;
        else ++surfaced;
    }
    EXPECT_EQ(pointsOnly, 3);
    EXPECT_EQ(surfaced, 3);  // the first run's
    EXPECT_NE(run("status " + shot + set).out.find("surface  done     3 [1-3]"), std::string::npos);
    // each is the frame's cache, particle for particle, 36 bytes each after the header
    for (int f : {1, 3}) {
        const fs::path ply = d / fmt::format("out/points/p.000{}.ply", f);
        std::ifstream in(ply, std::ios::binary);
        for (std::string l; std::getline(in, l) && l != "end_header";) {}
        EXPECT_EQ(fs::file_size(ply) - std::uintmax_t(in.tellg()), 384u * 36u) << f;
        const sphfx::ParticleFrame cache = sphfx::readParticleCache(d / fmt::format("out/cache/particles.000{}.vdb", f));
        const sphfx::ParticleFrame pts = sphfx::readPointsPly(ply);
        ASSERT_EQ(pts.size(), cache.size()) << f;
        EXPECT_EQ(pts.px, cache.px) << f;
        EXPECT_EQ(pts.vy, cache.vy) << f;
        EXPECT_EQ(pts.density, cache.density) << f;
        EXPECT_EQ(pts.id, cache.id) << f;
    }
    // removed: status says stale, the next surface writes it again (and only it)
    fs::remove(d / "out/points/p.0002.ply");
    EXPECT_NE(run("status " + shot + set).out.find("stale     1 [2]"), std::string::npos);
    ASSERT_EQ(run("surface " + shot + " -q" + set).code, 0);
    EXPECT_TRUE(fs::exists(d / "out/points/p.0002.ply"));
    // a pattern without a frame token or not .ply is refused up front
    const CmdResult noToken = run("surface " + shot + " --set outputs.points=points.ply");
    EXPECT_EQ(noToken.code, 2);
    EXPECT_NE(noToken.out.find("outputs.points: pattern has no frame token"), std::string::npos) << noToken.out;
    const CmdResult notPly = run("surface " + shot + " --set outputs.points=p.####.csv");
    EXPECT_EQ(notPly.code, 2);
    EXPECT_NE(notPly.out.find("outputs.points: point clouds are PLY files"), std::string::npos) << notPly.out;
    fs::remove_all(d);
}

TEST(Cli, PreviewMovieHasEveryFrameWhenFfmpegIsInstalled) {
    if (std::system("command -v ffmpeg >/dev/null 2>&1 && command -v ffprobe >/dev/null 2>&1") != 0)
        GTEST_SKIP() << "ffmpeg is not installed: previews make no mp4 (the message is tested below)";
    const fs::path d = makeShot("movie", "preview: {resolution: [160, 90]}\n", "1-5");
    const std::string shot = (d / "shot.yaml").string();
    ASSERT_EQ(run("sim " + shot + " -q").code, 0);
    const CmdResult r = run("preview " + shot);
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("movie: " + (d / "out/preview/preview.mp4").string()), std::string::npos) << r.out;
    const std::string probe = "ffprobe -v error -count_frames -select_streams v:0 -show_entries "
                              "stream=nb_read_frames,width,height,r_frame_rate -of csv=p=0 " +
                              (d / "out/preview/preview.mp4").string();
    FILE* p = ::popen(probe.c_str(), "r");
    char buf[256] = {};
    const std::size_t n = std::fread(buf, 1, sizeof buf - 1, p);
    ::pclose(p);
    EXPECT_EQ(std::string(buf, n), "160,90,60/1,5\n");  // every frame, at the shot's fps
    fs::remove_all(d);
}

TEST(Cli, PreviewWithoutFfmpegSaysHowToGetTheMovie) {
    const fs::path d = makeShot("nomovie", "preview: {resolution: [160, 90]}\n", "1-2");
    const std::string shot = (d / "shot.yaml").string();
    ASSERT_EQ(run("sim " + shot + " -q").code, 0);
    const CmdResult r = timedRun("PATH=/nonexistent", "preview " + shot).r;
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("no mp4: ffmpeg is not installed (apt-get install ffmpeg)"), std::string::npos) << r.out;
    EXPECT_TRUE(fs::exists(d / "out/preview/contact_sheet.png"));
    EXPECT_FALSE(fs::exists(d / "out/preview/preview.mp4"));
    fs::remove_all(d);
}

TEST(Cli, DiskFullIsAClearErrorAndEarlierFramesStayIntact) {
    // A small tmpfs as the output folder (needs root to mount), at 13 sizes
    // 4 KiB apart: a frame writes ~40 KiB (checkpoint, cache, manifest, log),
    // so the disk fills in each of its writes in some run, the cache's too.
    // OpenVDB's io::File never checked its stream: a cache cut short there
    // was renamed into place (found on a 3 MiB tmpfs), which one size alone
    // (600 KiB) did not happen to hit.
    bool cacheWriteFailed = false;
    for (int kib = 600; kib <= 648; kib += 4) {
        SCOPED_TRACE(::testing::Message() << kib << " KiB");
        const fs::path d = makeShot("full", "", "1-40");
        const fs::path mnt = d / "out";
        if (!mountTmpfs(mnt, kib)) GTEST_SKIP() << "cannot mount a small tmpfs here";
        const CmdResult r = run("sim " + (d / "shot.yaml").string() + " -q");
        EXPECT_EQ(r.code, 3) << r.out;
        EXPECT_TRUE(r.out.find("No space") != std::string::npos || r.out.find("disk full") != std::string::npos ||
                    r.out.find("write failed") != std::string::npos)
            << r.out;
        cacheWriteFailed = cacheWriteFailed || r.out.find("/cache/particles.") != std::string::npos;
        // every cache on disk is complete, and status agrees with what is there
        int complete = 0;
        for (const auto& e : fs::directory_iterator(d / "out/cache")) complete += e.path().extension() == ".vdb";
        EXPECT_GT(complete, 0);
        EXPECT_LT(complete, 40);
        const CmdResult st = run("status " + (d / "shot.yaml").string());
        // status re-hashes every cache against its manifest: the frames on disk
        // are exactly 1..complete, all valid
        EXPECT_NE(st.out.find(doneFirst("sim", complete)), std::string::npos) << st.out;
        // every line of the log parses (a record the disk cut short was left
        // half written, and the next run's first record appended to it), and
        // every frame on disk has its record (one whose record did not fit
        // was kept without it)
        std::set<int> recorded;
        std::vector<nlohmann::json> log;
        EXPECT_NO_THROW(log = simLog(d)) << "a line of the log is not JSON";
        for (const auto& rec : log)
            if (rec.value("type", "") == "frame") recorded.insert(rec.at("frame").get<int>());
        for (int f = 1; f <= complete; ++f) EXPECT_TRUE(recorded.count(f)) << "frame " << f << " has no log record";
        std::printf("%d KiB: disk full after %d frames: %s", kib, complete, r.out.c_str());
        for (const auto& e : fs::directory_iterator(d / "out/cache"))
            EXPECT_EQ(e.path().filename().string().rfind(".", 0), std::string::npos) << "temporary left: " << e.path();
        ::umount(mnt.c_str());
        fs::remove_all(d);
    }
    EXPECT_TRUE(cacheWriteFailed) << "no size made a cache's own write fail";
}

TEST(Cli, ALogRecordThatDoesNotFitTakesItsFrameWithIt) {
    // Only the logs' folder on a small tmpfs (16 KiB: the run's first record
    // and a dozen frames'), so that the disk runs out in a frame's record,
    // after its cache and manifest were written. The previous binary left
    // half the record in the log (the next run appended to that line) and
    // the frame done on disk without its record; now the half record is cut
    // back off and the frame's cache and manifest go with it. (The sweep
    // above makes the log's own write fail at some sizes only, depending on
    // the records' bytes: it did in the Release build, not under ASan.)
    const fs::path d = makeShot("logfull", "", "1-60");
    const fs::path mnt = d / "out/logs";
    if (!mountTmpfs(mnt, 16)) GTEST_SKIP() << "cannot mount a small tmpfs here";
    const CmdResult r = run("sim " + (d / "shot.yaml").string() + " -q");
    EXPECT_EQ(r.code, 3) << r.out;
    EXPECT_NE(r.out.find("cannot append to the log"), std::string::npos) << r.out;
    std::vector<nlohmann::json> log;
    ASSERT_NO_THROW(log = simLog(d)) << "a line of the log is not JSON";
    std::set<int> recorded;
    for (const auto& rec : log)
        if (rec.value("type", "") == "frame") recorded.insert(rec.at("frame").get<int>());
    ASSERT_FALSE(recorded.empty());
    const int n = int(recorded.size());
    EXPECT_EQ(*recorded.rbegin(), n) << "the records are frames 1..n";
    EXPECT_LT(n, 60);
    int caches = 0;
    for (const auto& e : fs::directory_iterator(d / "out/cache")) caches += e.path().extension() == ".vdb";
    EXPECT_EQ(caches, n) << "a cache without its log record was kept";
    const CmdResult st = run("status " + (d / "shot.yaml").string());
    EXPECT_NE(st.out.find(doneFirst("sim", n)), std::string::npos) << st.out;
    ::umount(mnt.c_str());
    fs::remove_all(d);
}

TEST(Cli, SurfacingOntoAFullDiskLeavesNoFrameHalfDone) {
    // The surface folder on a small tmpfs (root: mount), each frame a ~260 KB
    // mesh then a ~170 KB volume: 600 KiB runs out in frame 2's mesh, 800 in
    // its volume, 1000 in frame 3's mesh. A frame whose volume does not fit
    // kept its mesh, which no manifest named (status: stale); now both go.
    const fs::path d = makeShot("surffull", "", "1-6");
    ASSERT_EQ(run("sim " + (d / "shot.yaml").string() + " -q").code, 0);
    bool volumeFailed = false;
    for (int kib : {600, 800, 1000}) {
        SCOPED_TRACE(::testing::Message() << kib << " KiB");
        const fs::path mnt = d / "out/surface";
        fs::remove_all(mnt);
        fs::remove_all(d / "out/.sphfx/surface");
        if (!mountTmpfs(mnt, kib)) GTEST_SKIP() << "cannot mount a small tmpfs here";
        const CmdResult r = run("surface " + (d / "shot.yaml").string() + " -q");
        EXPECT_EQ(r.code, 3) << r.out;
        EXPECT_NE(r.out.find("/surface/surface.0"), std::string::npos) << r.out;
        volumeFailed = volumeFailed || r.out.find(".vdb: write failed") != std::string::npos;
        int meshes = 0, volumes = 0;
        for (const auto& e : fs::directory_iterator(mnt)) {
            meshes += e.path().extension() == ".obj";
            volumes += e.path().extension() == ".vdb";
            EXPECT_EQ(e.path().filename().string().rfind(".", 0), std::string::npos) << "temporary left: " << e.path();
        }
        EXPECT_EQ(meshes, volumes) << r.out;
        EXPECT_GT(meshes, 0);
        const CmdResult st = run("status " + (d / "shot.yaml").string());
        EXPECT_NE(st.out.find(doneFirst("surface", meshes)), std::string::npos) << st.out;
        ::umount(mnt.c_str());
    }
    EXPECT_TRUE(volumeFailed) << "no size made a volume's write fail";
    fs::remove_all(d);
}

TEST(Cli, PreviewingOntoAFullDiskLeavesNoImageWithoutItsManifest) {
    // Each preview frame is a PNG (in out/preview) and then its manifest (in
    // out/.sphfx/preview). With the manifests' folder on a tmpfs of 8 KiB
    // (it holds one manifest) frame 2's PNG was kept when its manifest did not
    // fit: an image `status` does not count, which a viewer reading the
    // sequence shows. With the images' folder on a tmpfs of 40 KiB a PNG's
    // own write fails.
    const fs::path d = makeShot("prevfull", "preview: {resolution: [320, 180]}\n", "1-6");
    const std::string shot = (d / "shot.yaml").string();
    ASSERT_EQ(run("sim " + shot + " -q").code, 0);
    for (const char* full : {".sphfx/preview", "preview"}) {
        SCOPED_TRACE(full);
        fs::remove_all(d / "out/preview");
        fs::remove_all(d / "out/.sphfx/preview");
        const fs::path mnt = d / "out" / full;
        // a 320 x 180 preview is ~10-30 KiB: 40 KiB hold one or two
        if (!mountTmpfs(mnt, std::string(full) == "preview" ? 40 : 8)) GTEST_SKIP() << "cannot mount a small tmpfs here";
        const CmdResult r = run("preview " + shot + " -q --no-movie");
        EXPECT_EQ(r.code, 3) << r.out;
        EXPECT_NE(r.out.find(std::string("out/") + full + "/"), std::string::npos) << r.out;
        int images = 0, manifests = 0;
        for (const auto& e : fs::directory_iterator(d / "out/preview")) {
            images += e.path().extension() == ".png";
            EXPECT_EQ(e.path().filename().string().rfind(".", 0), std::string::npos) << "temporary left: " << e.path();
        }
        for (const auto& e : fs::directory_iterator(d / "out/.sphfx/preview")) manifests += e.path().extension() == ".json";
        EXPECT_EQ(images, manifests) << r.out;
        EXPECT_GT(images, 0) << r.out;
        EXPECT_LT(images, 6) << r.out;
        const CmdResult st = run("status " + shot);
        EXPECT_NE(st.out.find(doneFirst("preview", images)), std::string::npos) << st.out;
        ::umount(mnt.c_str());
    }
    fs::remove_all(d);
}

TEST(Cli, SigtermStopsAtAFrameBoundaryWithExitFour) {
    const fs::path d = makeShot("term", "", "1-200");
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
        const std::string shot = (d / "shot.yaml").string();
        ::execl(SPHFX_BINARY, SPHFX_BINARY, "sim", shot.c_str(), "-q", "--threads", "1", (char*)nullptr);
        ::_exit(127);
    }
    for (int i = 0; i < 500 && !fs::exists(d / "out/cache/particles.0003.vdb"); ++i) ::usleep(10000);
    ::kill(pid, SIGTERM);
    int st = 0;
    ::waitpid(pid, &st, 0);
    ASSERT_TRUE(WIFEXITED(st));
    EXPECT_EQ(WEXITSTATUS(st), 4);
    // every frame on disk is complete and valid; the run resumes from there
    const CmdResult s = run("status " + (d / "shot.yaml").string() + " --json");
    EXPECT_NE(s.out.find("\"stale_count\": 0"), std::string::npos) << s.out;
    fs::remove_all(d);
}

TEST(Cli, ShotTooBigForMemoryIsRefusedBeforeAllocating) {
    const fs::path d = makeShot("big");
    // 3.8e8 particles, ~45 GiB: refused by check and by sim, nothing written
    const CmdResult c = run("check " + (d / "shot.yaml").string() + " --set particle_spacing=0.00005");
    EXPECT_EQ(c.code, 2);
    EXPECT_NE(c.out.find("particles: the shot needs ~"), std::string::npos) << c.out;
    EXPECT_NE(c.out.find("GiB limit"), std::string::npos) << c.out;
    EXPECT_NE(c.out.find("; use a larger particle_spacing"), std::string::npos) << c.out;
    const CmdResult s = run("sim " + (d / "shot.yaml").string() + " --set particle_spacing=0.00005");
    EXPECT_EQ(s.code, 2);
    EXPECT_FALSE(fs::exists(d / "out"));
    {
        // most of them from an emitter: the advice is its rate, not the spacing
        const fs::path e = makeShot("big_emitter", R"(    emitters:
      - {shape: box, box: {min: [0.05, 0.07, 0], max: [0.1, 0.09, 0.02]}, rate: 1e10}
)");
        const CmdResult r = run("check " + (e / "shot.yaml").string());
        EXPECT_EQ(r.code, 2);
        EXPECT_NE(r.out.find("(384 filled, up to 333333334 from emitters alive at once): lower an emitter's rate or "
                             "give it a lifetime"),
                  std::string::npos)
            << r.out;
        fs::remove_all(e);
    }
    // and a small limit from the environment applies to a normal shot
    const CmdResult e = run("check " + (d / "shot.yaml").string() + " 2>&1; SPHFX_MEMORY_LIMIT=1000 " +
                            std::string(SPHFX_BINARY) + " check " + (d / "shot.yaml").string());
    EXPECT_EQ(e.code, 2) << e.out;
    fs::remove_all(d);
}

TEST(Cli, AFluidInAHugeTankCostsWhatItCostsInATightOne) {
    // The neighbour grid stores only occupied cells: the same fluid in a
    // 100 m tank (10^12 cells of h, 4 TB as a dense array) is checked with
    // the same memory estimate and simulated like the tight one.
    const fs::path d = makeShot("hugetank");
    const std::string shot = (d / "shot.yaml").string();
    auto estimate = [](const std::string& out) {
        const auto at = out.find("memory          ~");
        return at == std::string::npos ? std::string() : out.substr(at, out.find('\n', at) - at);
    };
    const CmdResult tight = run("check " + shot);
    const CmdResult huge = run("check " + shot + " --set 'domain.max=[100, 100, 100]'");
    ASSERT_EQ(tight.code, 0) << tight.out;
    ASSERT_EQ(huge.code, 0) << huge.out;
    EXPECT_FALSE(estimate(huge.out).empty()) << huge.out;
    EXPECT_EQ(estimate(tight.out), estimate(huge.out));
    const CmdResult sim = run("sim " + shot + " --frames 1-2 --set 'domain.max=[100, 100, 100]'");
    ASSERT_EQ(sim.code, 0) << sim.out;
    EXPECT_TRUE(fs::exists(d / "out/cache/particles.0002.vdb"));
    // The cell index has 21 bits per axis: beyond, a shot error at domain.max.
    const CmdResult far = run("check " + shot + " --set 'domain.max=[100000, 1, 1]'");
    EXPECT_EQ(far.code, 2) << far.out;
    EXPECT_NE(far.out.find("domain.max"), std::string::npos) << far.out;
    EXPECT_NE(far.out.find("the neighbour grid can index"), std::string::npos) << far.out;
    fs::remove_all(d);
}

TEST(Cli, MemoryCheckCountsTheChosenMethodsState) {
    // DFSPH keeps each particle's neighbours (~0.3 KB): check's estimate and
    // the memory limit count the method's state, so a limit that a WCSPH
    // run fits in refuses the same shot under DFSPH.
    const fs::path d = makeShot("memmethod");
    const std::string shot = (d / "shot.yaml").string();
    auto mib = [](const std::string& out) {
        const auto at = out.find("memory          ~");
        return at == std::string::npos ? -1.0 : std::stod(out.substr(at + 17));
    };
    const CmdResult w = run("check " + shot + " --set particle_spacing=0.002");
    const CmdResult f = run("check " + shot + " --set particle_spacing=0.002 --set solver.method=dfsph");
    ASSERT_EQ(w.code, 0) << w.out;
    ASSERT_EQ(f.code, 0) << f.out;
    const double mw = mib(w.out), mf = mib(f.out);
    // The two estimates differ by the particles times the difference of the
    // methods' figures (both printed to 0.1 MiB).
    const auto at = f.out.find("\nparticles ");
    ASSERT_NE(at, std::string::npos) << f.out;
    const double n = std::stod(f.out.substr(at + 11));
    const double extra =
        n * (sphfx::solverMethod("dfsph").bytesPerParticle - sphfx::solverMethod("wcsph").bytesPerParticle) / 1048576.0;
    std::printf("estimates: wcsph %.1f MiB, dfsph %.1f MiB (%.0f particles: %.2f MiB more state)\n", mw, mf, n,
                extra);
    EXPECT_GT(mw, 0.0) << w.out;
    EXPECT_GT(extra, 1.0);
    EXPECT_NEAR(mf - mw, extra, 0.1) << f.out;
    const std::string limit = "SPHFX_MEMORY_LIMIT=" + std::to_string(long(0.5 * (mw + mf) * 1048576.0));
    const CmdResult wl = timedRun(limit, "check " + shot + " --set particle_spacing=0.002").r;
    EXPECT_EQ(wl.code, 0) << wl.out;
    const CmdResult fl = timedRun(limit, "check " + shot + " --set particle_spacing=0.002 --set solver.method=dfsph").r;
    EXPECT_EQ(fl.code, 2) << fl.out;
    EXPECT_NE(fl.out.find("particles: the shot needs ~"), std::string::npos) << fl.out;
    fs::remove_all(d);
}

// Geometry that cannot be built is refused up front, fast, with its line.
namespace {
/// The torus_box scene; `scale` goes into the collider's transform,
/// `extra` are further collider keys.
fs::path torusShot(const std::string& name, const std::string& scale, const std::string& extra = "",
                   const std::string& mesh = "torus.obj") {
    const fs::path d = fs::temp_directory_path() / ("sphfx_geo_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    fs::copy_file(fs::path(SPHFX_CONFIGS_DIR) / "geometry/torus.obj", d / "torus.obj");
    std::ofstream(d / "shot.yaml") << R"(frames: 1-2
fps: 24
output: out
domain: {min: [0, 0, 0], max: [1, 1, 1]}
particle_spacing: 0.0135
fluids:
  - {name: water, rest_density: 1000, viscosity: 0.001, stiffness: 1500,
     sources: [{box: {min: [0.25, 0.55, 0.25], max: [0.75, 0.85, 0.75]}}]}
colliders:
  - name: torus
    mesh: )" << mesh << R"(
    transform: {rotate: [15, 0, 0], translate: [0.5, 0.3, 0.5])"
                                  << scale << "}\n" << extra;
    return d;
}
} // namespace

TEST(CliGeometry, AMeshInMillimetresReadAsMetresIsCutToTheDomainNotBuiltWhole) {
    const fs::path d = torusShot("unit_slip", ", scale: 1000");
    const Timed t = timedRun("", "check " + (d / "shot.yaml").string());
    std::printf("check of the torus at scale 1000: %.2f s\n", t.seconds);
    EXPECT_EQ(t.r.code, 0) << t.r.out;
    EXPECT_LT(t.seconds, 5.0);
    EXPECT_NE(t.r.out.find("shot.yaml:11:11: colliders[0].mesh: no part of the collider is within reach of the domain"),
              std::string::npos)
        << t.r.out;
    fs::remove_all(d);
}

TEST(CliGeometry, OneStrayVertexIsRefusedNamingTheFileAndTheVertex) {
    const fs::path d = torusShot("stray", "", "", "stray.obj");
    std::ifstream in(d / "torus.obj");
    std::ostringstream out;
    int v = 0;
    for (std::string line; std::getline(in, line);)
        out << (line.rfind("v ", 0) == 0 && ++v == 100 ? std::string("v 1e38 0 0") : line) << "\n";
    std::ofstream(d / "stray.obj") << out.str();
    const Timed t = timedRun("", "check " + (d / "shot.yaml").string());
    std::printf("check of the torus with a vertex at 1e38: %.2f s\n", t.seconds);
    EXPECT_EQ(t.r.code, 2) << t.r.out;
    EXPECT_LT(t.seconds, 5.0);
    EXPECT_NE(t.r.out.find("shot.yaml:11:11: colliders[0].mesh: " + (d / "stray.obj").string() + ": a vertex is at (1e+38, "),
              std::string::npos)
        << t.r.out;
    fs::remove_all(d);
}

TEST(CliGeometry, ALevelSetOverTheMemoryLimitIsRefusedBeforeItIsBuilt) {
    // voxel 1 mm: ~55 M band voxels, ~1 GiB to build
    const fs::path d = torusShot("too_fine", "", "    voxel_size: 0.001\n");
    const Timed t = timedRun("SPHFX_MEMORY_LIMIT=1.5e9", "check " + (d / "shot.yaml").string());
    std::printf("check refusing a 1 GiB level set: %.2f s\n", t.seconds);
    EXPECT_EQ(t.r.code, 2) << t.r.out;
    EXPECT_LT(t.seconds, 5.0);
    EXPECT_NE(t.r.out.find("shot.yaml:11:11: colliders[0].mesh: " + (d / "torus.obj").string() + ": its level set needs ~1."),
              std::string::npos)
        << t.r.out;
    fs::remove_all(d);
}

// An allocation that fails anyway (the estimate allowed it: the machine has
// less than it says) ends in a typed error and exit 2, never terminate().
TEST(CliGeometry, RunningOutOfMemoryWhileBuildingIsAnErrorNotAnAbort) {
#if defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "AddressSanitizer reserves terabytes of address space: an address-space limit cannot apply";
#endif
    const fs::path d = torusShot("oom", "", "    voxel_size: 0.001\n");
    const Timed t = timedRun("SPHFX_MEMORY_LIMIT=1e12 prlimit --as=500000000", "check " + (d / "shot.yaml").string());
    std::printf("check under a 500 MB address-space limit: exit %d after %.2f s\n", t.r.code, t.seconds);
    EXPECT_EQ(t.r.code, 2) << t.r.out;
    EXPECT_NE(t.r.out.find("colliders[0].mesh: " + (d / "torus.obj").string() + ": out of memory building its level set"),
              std::string::npos)
        << t.r.out;
    EXPECT_EQ(t.r.out.find("terminate called"), std::string::npos) << t.r.out;
    fs::remove_all(d);
}
