// Helpers the sim-stage tests share (test_resume, test_scene_shots,
// test_preroll): quiet stage options, every frame's cache hash, the stage on
// one thread against two.
#pragma once

#include "content_hash.h"
#include "shot.h"
#include "sim_stage.h"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include <unistd.h>

namespace sphfx::test {

/// An empty folder in the temp directory, named for the test and process,
/// holding `yaml` as shot.yaml.
inline std::filesystem::path shotFolder(const std::string& name, const std::string& yaml) {
    const std::filesystem::path dir =
        std::filesystem::temp_directory_path() / ("sphfx_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    std::ofstream(dir / "shot.yaml") << yaml;
    return dir;
}

inline SimStageOptions quiet() {
    SimStageOptions o;
    o.quiet = true;
    return o;
}

/// The content hash of each of the shot's frames' particle cache.
inline std::map<int, uint64_t> cacheHashes(const Shot& s) {
    std::map<int, uint64_t> h;
    for (int f : s.frames) h[f] = hashFile(s.particlePath(f));
    return h;
}

/// The shot's sim stage on two threads, then (its output folder removed) on
/// one: expects the same caches, bit for bit, and returns their hashes.
inline std::map<int, uint64_t> sameOnOneAndTwoThreads(const Shot& shot) {
    tbb::task_arena(2).execute([&] { runSimStage(shot, quiet()); });
    const auto reference = cacheHashes(shot);
    std::filesystem::remove_all(shot.outputDir);
    tbb::task_arena(1).execute([&] { runSimStage(shot, quiet()); });
    EXPECT_EQ(cacheHashes(shot), reference) << "1 thread differs from 2";
    return reference;
}

} // namespace sphfx::test
