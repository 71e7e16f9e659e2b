// Resumable simulation: checkpoints give bitwise the same frames as an
// uninterrupted run; corrupt or missing files are detected and recomputed;
// a changed parameter invalidates; SIGKILL at random points loses nothing.
#include "checkpoint.h"
#include "content_hash.h"
#include "errors.h"
#include "frame_jobs.h"
#include "shot.h"
#include "sim_stage.h"
#include "surface_stage.h"

#include "stage_test_util.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <tbb/task_arena.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <algorithm>
#include <map>
#include <random>
#include <sstream>
#include <thread>

using namespace sphfx;
using sphfx::test::cacheHashes;
using sphfx::test::quiet;
namespace fs = std::filesystem;

namespace {
fs::path makeShot(const std::string& name) {
    return sphfx::test::shotFolder("resume_" + name, R"(frames: 1-8
fps: 60
output: out
domain: {min: [0, 0, 0], max: [0.12, 0.1, 0.02]}
particle_spacing: 0.004
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 200
    sources:
      - box: {min: [0, 0, 0], max: [0.04, 0.08, 0.02]}
)");
}
} // namespace

TEST(Resume, FromACheckpointIsBitwiseTheUninterruptedRun) {
    const fs::path d = makeShot("ckpt");
    const Shot shot = loadShot(d / "shot.yaml");
    runSimStage(shot, quiet());
    const auto reference = cacheHashes(shot);
    fs::remove_all(d / "out");
    SimStageOptions part = quiet();
    part.frames = std::vector<int>{1, 2, 3, 4};
    runSimStage(shot, part);                 // "interrupted" after frame 4
    const SimStageResult r = runSimStage(shot, quiet());
    EXPECT_EQ(r.resumedFromFrame, 4);
    EXPECT_EQ(r.framesUpToDate, 4);
    EXPECT_EQ(r.framesWritten, 4);
    EXPECT_EQ(cacheHashes(shot), reference);
    // only the newest two checkpoints are kept, across runs
    std::vector<std::string> cps;
    for (const auto& e : fs::directory_iterator(d / "out/.sphfx/checkpoints")) cps.push_back(e.path().filename());
    std::sort(cps.begin(), cps.end());
    EXPECT_EQ(cps, (std::vector<std::string>{"sim.0007.ckpt", "sim.0008.ckpt"}));
    // Nothing to do the second time.
    const SimStageResult again = runSimStage(shot, quiet());
    EXPECT_EQ(again.framesWritten, 0);
    EXPECT_EQ(again.framesUpToDate, 8);
    fs::remove_all(d);
}

// The same for DFSPH, whose warm-start pressures are checkpointed state
// (ParticleFrame::state): frames resumed at frame 4 are the uninterrupted
// run's bit for bit, and one thread's run is two threads' (the whole stage:
// the density solve's stopping rule sums exactly, sph_core.h).
TEST(Resume, DfsphFromACheckpointIsBitwiseTheUninterruptedRunOnAnyThreadCount) {
    const fs::path d = makeShot("dfsph");
    const Shot shot = loadShot(d / "shot.yaml", {"solver.method=dfsph"});
    const auto reference = sphfx::test::sameOnOneAndTwoThreads(shot);
    fs::remove_all(d / "out");
    SimStageOptions part = quiet();
    part.frames = std::vector<int>{1, 2, 3, 4};
    tbb::task_arena two(2);
    two.execute([&] { runSimStage(shot, part); });
    SimStageResult r;
    two.execute([&] { r = runSimStage(shot, quiet()); });
    EXPECT_EQ(r.resumedFromFrame, 4);
    EXPECT_EQ(r.framesWritten, 4);
    EXPECT_EQ(cacheHashes(shot), reference) << "resumed at frame 4 differs";
    // the log carries both solves' iterations and residuals per frame
    std::ifstream log(shot.logPath());
    const std::string all((std::istreambuf_iterator<char>(log)), {});
    for (const char* key : {"\"density_solve\"", "\"divergence_solve\"", "\"iterations_mean\"", "\"error_last\""})
        EXPECT_NE(all.find(key), std::string::npos) << key;
    fs::remove_all(d);
}

TEST(Resume, CorruptFilesAreDetectedAndRecomputed) {
    const fs::path d = makeShot("corrupt");
    const Shot shot = loadShot(d / "shot.yaml");
    runSimStage(shot, quiet());
    const auto reference = cacheHashes(shot);
    const uint64_t ph = simParamsHash(shot);
    // truncate a cache
    fs::resize_file(shot.particlePath(6), fs::file_size(shot.particlePath(6)) / 2);
    EXPECT_FALSE(simFrameUpToDate(shot, 6, ph));
    // delete a manifest
    fs::remove(d / "out/.sphfx/sim/frame.0007.json");
    EXPECT_FALSE(simFrameUpToDate(shot, 7, ph));
    // flip a byte in the newest checkpoint before frame 6 (frames 7, 8 are kept)
    for (const auto& e : fs::directory_iterator(d / "out/.sphfx/checkpoints")) {
        std::fstream f(e.path(), std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(100);
        char c;
        f.seekg(100);
        f.get(c);
        f.seekp(100);
        f.put(char(c ^ 0x5a));
    }
    EXPECT_THROW(readCheckpoint(d / "out/.sphfx/checkpoints/sim.0008.ckpt"), IoError);
    const SimStageResult r = runSimStage(shot, quiet());
    EXPECT_EQ(r.resumedFromFrame, -1);  // every checkpoint corrupt: from the start
    EXPECT_EQ(r.framesWritten, 2);       // 6 (truncated), 7 (no manifest); 8 still matches
    EXPECT_EQ(cacheHashes(shot), reference);
    fs::remove_all(d);
}

TEST(Resume, ChangedParameterInvalidatesEveryFrame) {
    const fs::path d = makeShot("param");
    runSimStage(loadShot(d / "shot.yaml"), quiet());
    const Shot changed = loadShot(d / "shot.yaml", {"fluids.water.viscosity=0.01"});
    EXPECT_FALSE(simFrameUpToDate(changed, 1, simParamsHash(changed)));
    const SimStageResult r = runSimStage(changed, quiet());
    EXPECT_EQ(r.framesWritten, 8);
    EXPECT_EQ(r.resumedFromFrame, -1);
    fs::remove_all(d);
}

// A frame's time depends only on the first frame and fps: growing the range
// keeps every frame and checkpoint, and the resumed frames are the bytes of
// a run of the long range from scratch; a new first frame or fps redoes all.
TEST(Resume, ExtendingTheRangeKeepsFramesAndResumesBitwise) {
    const fs::path d = makeShot("extend");
    auto setFrames = [](const fs::path& dir, const std::string& from, const std::string& to) {
        std::ifstream in(dir / "shot.yaml");
        std::string text((std::istreambuf_iterator<char>(in)), {});
        text.replace(text.find(from), from.size(), to);
        std::ofstream(dir / "shot.yaml") << text;
    };
    // the reference: the long range from scratch (same folder: the cache's
    // metadata names the shot file)
    setFrames(d, "frames: 1-8", "frames: 1-12");
    runSimStage(loadShot(d / "shot.yaml"), quiet());
    const auto longRun = cacheHashes(loadShot(d / "shot.yaml"));
    fs::remove_all(d / "out");
    setFrames(d, "frames: 1-12", "frames: 1-8");
    runSimStage(loadShot(d / "shot.yaml"), quiet());
    setFrames(d, "frames: 1-8", "frames: 1-12");
    const Shot extended = loadShot(d / "shot.yaml");
    const SimStageResult r = runSimStage(extended, quiet());
    EXPECT_EQ(r.framesUpToDate, 8);
    EXPECT_EQ(r.resumedFromFrame, 8);
    EXPECT_EQ(r.framesWritten, 4);
    EXPECT_EQ(cacheHashes(extended), longRun);
    // shrinking keeps everything too
    setFrames(d, "frames: 1-12", "frames: 1-6");
    EXPECT_EQ(runSimStage(loadShot(d / "shot.yaml"), quiet()).framesUpToDate, 6);
    // another fps or first frame: a different trajectory, nothing is kept
    setFrames(d, "frames: 1-6", "frames: 1-12");
    const SimStageResult fps = runSimStage(loadShot(d / "shot.yaml", {"fps=50"}), quiet());
    EXPECT_EQ(fps.framesUpToDate, 0);
    EXPECT_EQ(fps.resumedFromFrame, -1);
    setFrames(d, "frames: 1-12", "frames: 2-12");
    const SimStageResult first = runSimStage(loadShot(d / "shot.yaml"), quiet());
    EXPECT_EQ(first.framesUpToDate, 0);
    EXPECT_EQ(first.resumedFromFrame, -1);
    EXPECT_EQ(first.framesWritten, 11);
    fs::remove_all(d);
}

// The surface stage checks its own log and names it (not the simulation's).
TEST(Resume, SurfacingLogThatCannotBeWrittenIsNamed) {
    const fs::path d = makeShot("surflog");
    const Shot shot = loadShot(d / "shot.yaml", {"frames=1-2", "outputs.surface_log=logs/blocked"});
    runSimStage(shot, quiet());
    fs::create_directories(d / "out/logs/blocked");  // a folder where the log should be
    SurfaceStageOptions so;
    so.quiet = true;
    try {
        runSurfaceStage(shot, so);
        FAIL() << "surfaced without a log";
    } catch (const IoError& e) {
        EXPECT_NE(std::string(e.what()).find("logs/blocked: cannot write the surfacing log"), std::string::npos) << e.what();
    }
    fs::remove_all(d);
}

TEST(Resume, SigkillAtRandomPointsLosesNothing) {
    const fs::path d = makeShot("kill");
    const Shot shot = loadShot(d / "shot.yaml");
    runSimStage(shot, quiet());
    const auto reference = cacheHashes(shot);
    std::mt19937 rng(20261213);
    // kill points spread over the length of one uninterrupted run
    const auto t0 = std::chrono::steady_clock::now();
    fs::remove_all(d / "out");
    ASSERT_EQ(std::system((std::string(SPHFX_BINARY) + " sim " + (d / "shot.yaml").string() + " -q --threads 1").c_str()), 0);
    const int runMs = int(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    std::uniform_int_distribution<int> delayMs(1, std::max(2, runMs * 9 / 10));
    int killedMidRun = 0;
    for (int k = 0; k < 10; ++k) {
        fs::remove_all(d / "out/cache");  // keep checkpoints/manifests of earlier attempts: resume uses them
        const pid_t pid = ::fork();
        ASSERT_GE(pid, 0);
        if (pid == 0) {
            const std::string shotPath = (d / "shot.yaml").string();
            ::execl(SPHFX_BINARY, SPHFX_BINARY, "sim", shotPath.c_str(), "-q", "--threads", "1", (char*)nullptr);
            ::_exit(127);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(delayMs(rng)));
        ::kill(pid, SIGKILL);
        int st = 0;
        ::waitpid(pid, &st, 0);
        killedMidRun += WIFSIGNALED(st) ? 1 : 0;
        runSimStage(shot, quiet());  // resume to completion
        ASSERT_EQ(cacheHashes(shot), reference) << "kill point " << k;
        for (const auto& e : fs::directory_iterator(d / "out/cache"))
            EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
        // and the log: every line a whole record (a kill while a record is
        // written leaves half a line, which the next run cuts off)
        std::ifstream log(d / "out/logs/sim.jsonl");
        int lines = 0;
        for (std::string l; std::getline(log, l); ++lines) EXPECT_TRUE(nlohmann::json::accept(l)) << "kill point " << k;
        EXPECT_GT(lines, 0);
    }
    EXPECT_GE(killedMidRun, 5);  // most kills landed while it was running
    fs::remove_all(d);
}

TEST(Resume, ConcurrentRunIsRefusedWhileTheLockIsHeld) {
    const fs::path d = makeShot("lock");
    const Shot shot = loadShot(d / "shot.yaml");
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
        const std::string shotPath = (d / "shot.yaml").string();
        ::execl(SPHFX_BINARY, SPHFX_BINARY, "sim", shotPath.c_str(), "-q", "--threads", "1", "--set",
                "particle_spacing=0.002", (char*)nullptr);
        ::_exit(127);
    }
    // wait until the child holds the lock (its log appears after locking)
    for (int i = 0; i < 200 && !fs::exists(d / "out/logs/sim.jsonl"); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    EXPECT_THROW(runSimStage(shot, quiet()), LockedError);
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
    // the dead holder's lock is gone with it
    EXPECT_NO_THROW(runSimStage(shot, quiet()));
    fs::remove_all(d);
}

TEST(Resume, SigkillDuringSurfacingLosesNothing) {
    const fs::path d = makeShot("killsurf");
    std::ofstream(d / "shot.yaml", std::ios::app) << "surface: {voxel_size: 0.001}\n";
    const Shot shot = loadShot(d / "shot.yaml");
    runSimStage(shot, quiet());
    SurfaceStageOptions so;
    so.quiet = true;
    runSurfaceStage(shot, so);
    std::map<int, std::pair<uint64_t, uint64_t>> reference;
    for (int f : shot.frames) reference[f] = {hashFile(shot.meshPath(f)), hashFile(shot.volumePath(f))};
    const auto t0 = std::chrono::steady_clock::now();
    so.force = true;
    runSurfaceStage(shot, so);
    const int runMs = int(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    so.force = false;
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> delayMs(1, std::max(2, runMs));
    for (int k = 0; k < 10; ++k) {
        fs::remove_all(d / "out/surface");
        const pid_t pid = ::fork();
        ASSERT_GE(pid, 0);
        if (pid == 0) {
            const std::string shotPath = (d / "shot.yaml").string();
            ::execl(SPHFX_BINARY, SPHFX_BINARY, "surface", shotPath.c_str(), "-q", "--threads", "1", (char*)nullptr);
            ::_exit(127);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(delayMs(rng)));
        ::kill(pid, SIGKILL);
        ::waitpid(pid, nullptr, 0);
        runSurfaceStage(shot, so);
        for (int f : shot.frames) {
            ASSERT_EQ(hashFile(shot.meshPath(f)), reference[f].first) << "kill " << k << " frame " << f;
            ASSERT_EQ(hashFile(shot.volumePath(f)), reference[f].second) << "kill " << k << " frame " << f;
        }
        // the resumed run removed the killed writer's temporaries
        for (const auto& e : fs::directory_iterator(d / "out/surface"))
            EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
    }
    fs::remove_all(d);
}

TEST(Resume, CheckpointKeepsTheSolversPerParticleState) {
    // DFSPH keeps warm-start pressures per particle (ParticleFrame::state):
    // a checkpoint must give them back bit for bit, and a state array of
    // the wrong length is corruption, not data.
    const fs::path d = fs::temp_directory_path() / ("sphfx_ckpt_state_" + std::to_string(::getpid()));
    fs::create_directories(d);
    SimCheckpoint c;
    c.particles.resize(3);
    for (int i = 0; i < 3; ++i) {
        c.particles.px[i] = float(i), c.particles.py[i] = c.particles.pz[i] = 0.5f;
        c.particles.vx[i] = c.particles.vy[i] = c.particles.vz[i] = 0.f;
        c.particles.id[i] = uint32_t(10 + i);
    }
    c.particles.state = {{1.5f, -0.0f, 3e-7f}, {0.f, 2.f, 1e30f}};
    c.nextId = 13;
    c.particles.timeSeconds = 0.25;
    writeCheckpoint(d / "a.ckpt", c);
    const SimCheckpoint r = readCheckpoint(d / "a.ckpt");
    ASSERT_EQ(r.particles.state.size(), 2u);
    for (std::size_t k = 0; k < 2; ++k)
        for (std::size_t i = 0; i < 3; ++i)
            EXPECT_EQ(std::memcmp(&r.particles.state[k][i], &c.particles.state[k][i], sizeof(float)), 0);
    c.particles.state[1].resize(2);
    writeCheckpoint(d / "b.ckpt", c);
    EXPECT_THROW(readCheckpoint(d / "b.ckpt"), IoError);
    fs::remove_all(d);
}

TEST(FrameLogFile, ALastLineCutShortIsRemovedWhenTheLogIsOpened) {
    // A run killed (or out of disk) in the middle of a record left half a
    // line; the next run's first record was appended to it: one line that
    // no JSON reader parses. Opening the log cuts the half line off.
    const fs::path d = fs::temp_directory_path() / ("sphfx_framelog_" + std::to_string(::getpid()));
    fs::create_directories(d);
    const fs::path log = d / "logs" / "sim.jsonl";
    {
        FrameLog l(log, "log");  // creates the folder and the file
        l.append(R"({"type":"run"})");
        l.append(R"({"type":"frame","frame":1})", 1);
    }
    {
        std::ofstream cut(log, std::ios::app);
        cut << R"({"type":"frame","fra)";
    }
    {
        FrameLog l(log, "log");
        l.append(R"({"type":"frame","frame":2})", 2);
    }
    std::ifstream in(log);
    std::stringstream all;
    all << in.rdbuf();
    EXPECT_EQ(all.str(), "{\"type\":\"run\"}\n{\"type\":\"frame\",\"frame\":1}\n{\"type\":\"frame\",\"frame\":2}\n");
    {  // a log that is one unfinished line is emptied
        std::ofstream only(log, std::ios::trunc);
        only << R"({"type":)";
    }
    { FrameLog l(log, "log"); }
    EXPECT_EQ(fs::file_size(log), 0u);
    fs::remove_all(d);
}

TEST(FrameLogFile, FarmTasksOpeningAndAppendingAtOnceLoseNoRecord) {
    // A stage's farm tasks append to one log. When they start, each cuts off
    // an unfinished last line; without a lock, a task that read the tail
    // before another appended cut that one's records off with it.
    const fs::path d = fs::temp_directory_path() / ("sphfx_framelog_farm_" + std::to_string(::getpid()));
    fs::create_directories(d);
    const fs::path log = d / "surface.jsonl";
    constexpr int kTasks = 8, kRecords = 40;
    for (int round = 0; round < 5; ++round) {
        // a task killed in the middle of a long record (the cut-off reads its
        // 256 KiB back to the line before, the window the others append in)
        std::ofstream(log, std::ios::trunc) << "{\"type\":\"surface\"}\n{\"type\":\"frame\",\"x\":\""
                                            << std::string(256 * 1024, 'x');
        int go[2];
        ASSERT_EQ(::pipe(go), 0);
        std::vector<pid_t> kids;
        for (int t = 0; t < kTasks; ++t) {
            const pid_t pid = ::fork();
            ASSERT_GE(pid, 0);
            if (pid == 0) {
                ::close(go[1]);
                char c;
                while (::read(go[0], &c, 1) < 0 && errno == EINTR) {  // all start when the parent closes its end
                }
                try {
                    FrameLog l(log, "surfacing log");
                    for (int k = 0; k < kRecords; ++k) l.append(fmt::format("{{\"task\":{},\"k\":{}}}", t, k), k);
                } catch (...) {
                    ::_exit(1);
                }
                ::_exit(0);
            }
            kids.push_back(pid);
        }
        ::close(go[0]);
        ::close(go[1]);
        for (const pid_t pid : kids) {
            int st = 0;
            ::waitpid(pid, &st, 0);
            EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0);
        }
        std::ifstream in(log);
        int lines = 0, bad = 0;
        for (std::string l; std::getline(in, l); ++lines)
            bad += !nlohmann::json::accept(l);
        EXPECT_EQ(bad, 0) << "round " << round;
        EXPECT_EQ(lines, 1 + kTasks * kRecords) << "round " << round;
    }
    fs::remove_all(d);
}

TEST(FrameLogFile, AnAppendThatFailsIsAnErrorNamingTheFrameAndTheLog) {
    FrameLog full("/dev/full", "log");
    try {
        full.append(R"({"type":"frame","frame":7})", 7);
        FAIL() << "no error";
    } catch (const IoError& e) {
        EXPECT_NE(std::string(e.what()).find("frame 7: cannot append to the log /dev/full (No space left on device)"),
                  std::string::npos)
            << e.what();
    }
}
