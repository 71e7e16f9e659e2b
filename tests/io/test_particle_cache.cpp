#include "errors.h"
#include "particle_cache.h"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>
#include <xxhash.h>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>

using namespace sphfx;
namespace fs = std::filesystem;

namespace {
fs::path tempDir(const std::string& name) {
    const fs::path d = fs::temp_directory_path() / ("sphfx_test_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
}
ParticleFrame sample(std::size_t n, bool multi) {
    ParticleFrame p;
    p.resize(n);
    p.pressure.resize(n);
    if (multi) p.fluid.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        p.px[i] = 0.01f * float(i % 17);
        p.py[i] = 0.013f * float(i % 5);
        p.pz[i] = -0.02f * float(i % 3);
        p.vx[i] = float(i);
        p.vy[i] = -float(i);
        p.vz[i] = 0.5f;
        p.density[i] = 1000.f + float(i);
        p.pressure[i] = 10.f * float(i);
        p.id[i] = uint32_t(1000 + i);
        if (multi) p.fluid[i] = uint8_t(i % 2);
    }
    return p;
}
} // namespace

TEST(ParticleCache, RoundTripsAttributesAndMetadata) {
    const fs::path dir = tempDir("cache");
    const ParticleFrame p = sample(500, true);
    CacheMetadata meta;
    meta.frame = 17;
    meta.timeSeconds = 0.6667;
    meta.strings["shot"] = "x.yaml";
    writeParticleCache(dir / "p.0017.vdb", p, 0.04f, meta);
    // atomic write: only the final file in the folder
    std::size_t files = 0;
    for (const auto& e : fs::directory_iterator(dir)) {
        ++files;
        EXPECT_EQ(e.path().filename(), "p.0017.vdb");
    }
    EXPECT_EQ(files, 1u);
    CacheMetadata back;
    const ParticleFrame q = readParticleCache(dir / "p.0017.vdb", &back);
    EXPECT_EQ(back.frame, 17);
    EXPECT_DOUBLE_EQ(back.timeSeconds, 0.6667);
    EXPECT_EQ(back.strings["shot"], "x.yaml");
    ASSERT_EQ(q.size(), p.size());
    ASSERT_EQ(q.fluid.size(), p.size());
    std::map<uint32_t, std::size_t> at;
    for (std::size_t i = 0; i < q.size(); ++i) at[q.id[i]] = i;
    for (std::size_t i = 0; i < p.size(); ++i) {
        const std::size_t j = at.at(p.id[i]);
        EXPECT_NEAR(q.px[j], p.px[i], 1e-6);
        EXPECT_NEAR(q.py[j], p.py[i], 1e-6);
        EXPECT_NEAR(q.pz[j], p.pz[i], 1e-6);
        EXPECT_EQ(q.vx[j], p.vx[i]);
        EXPECT_EQ(q.density[j], p.density[i]);
        EXPECT_EQ(q.pressure[j], p.pressure[i]);
        EXPECT_EQ(q.fluid[j], p.fluid[i]);
    }
    fs::remove_all(dir);
}

TEST(ParticleCache, ManyLeavesDecodeInParallelToTheSameFrame) {
    // 30,000 particles over 3 m at voxel 1 cm: thousands of leaves, decoded
    // in parallel into their tree-order slots. One and two threads give
    // the same frame to the bit, and every attribute comes back by id.
    const fs::path dir = tempDir("leaves");
    ParticleFrame p = sample(30000, true);
    p.death.assign(p.size(), std::numeric_limits<float>::infinity());
    for (std::size_t i = 0; i < p.size(); ++i) {
        p.px[i] = 3.f * float((i * 7919) % 30000) / 30000.f;
        p.py[i] = 0.5f * float((i * 104729) % 30000) / 30000.f;
        if (i % 3 == 0) p.death[i] = 2.f + 0.001f * float(i % 100);
    }
    p.timeSeconds = 1.0;
    CacheMetadata meta;
    meta.timeSeconds = p.timeSeconds;
    writeParticleCache(dir / "p.vdb", p, 0.01f, meta);
    ParticleFrame one, two;
    tbb::task_arena(1).execute([&] { one = readParticleCache(dir / "p.vdb"); });
    tbb::task_arena(2).execute([&] { two = readParticleCache(dir / "p.vdb"); });
    ASSERT_EQ(one.size(), p.size());
    for (const auto& [a, b] : {std::pair{&one.px, &two.px}, {&one.py, &two.py}, {&one.pz, &two.pz},
                               {&one.vx, &two.vx}, {&one.density, &two.density}, {&one.pressure, &two.pressure},
                               {&one.death, &two.death}})
        EXPECT_TRUE(std::equal(a->begin(), a->end(), b->begin(), b->end(),
                               [](float x, float y) { return std::memcmp(&x, &y, sizeof x) == 0; }));
    EXPECT_EQ(one.id, two.id);
    EXPECT_EQ(one.fluid, two.fluid);
    std::map<uint32_t, std::size_t> at;
    for (std::size_t i = 0; i < one.size(); ++i) at[one.id[i]] = i;
    ASSERT_EQ(at.size(), p.size());
    for (std::size_t i = 0; i < p.size(); ++i) {
        const std::size_t j = at.at(p.id[i]);
        ASSERT_NEAR(one.px[j], p.px[i], 1e-6);
        ASSERT_NEAR(one.py[j], p.py[i], 1e-6);
        ASSERT_EQ(one.vy[j], p.vy[i]);
        ASSERT_EQ(one.density[j], p.density[i]);
        ASSERT_EQ(one.fluid[j], p.fluid[i]);
        if (std::isinf(p.death[i])) ASSERT_TRUE(std::isinf(one.death[j]));
        else ASSERT_NEAR(one.death[j], p.death[i], 1e-5);
    }
    fs::remove_all(dir);
}

TEST(ParticleCache, EmptyFrameIsAValidFile) {
    const fs::path dir = tempDir("empty");
    writeParticleCache(dir / "e.vdb", ParticleFrame{}, 0.1f, CacheMetadata{});
    EXPECT_EQ(readParticleCache(dir / "e.vdb").size(), 0u);
    fs::remove_all(dir);
}

// OpenVDB writes a random UUID into each header; the cache's is the xxHash
// of the file with those 36 bytes zeroed, so writing a frame twice gives the
// same bytes (resume and manifests rely on it). The file spans several of
// the stamp's 1 MiB read blocks.
TEST(ParticleCache, HeaderUuidIsTheContentHashOfTheWholeFile) {
    const fs::path dir = tempDir("uuid");
    const ParticleFrame p = sample(300000, true);
    writeParticleCache(dir / "a.vdb", p, 0.04f, CacheMetadata{});
    writeParticleCache(dir / "b.vdb", p, 0.04f, CacheMetadata{});
    auto bytes = [](const fs::path& f) {
        std::ifstream in(f, std::ios::binary);
        return std::string((std::istreambuf_iterator<char>(in)), {});
    };
    std::string a = bytes(dir / "a.vdb");
    ASSERT_GT(a.size(), std::size_t(1) << 20);  // more than one block
    EXPECT_TRUE(a == bytes(dir / "b.vdb"));
    constexpr std::size_t kAt = 21, kLen = 36;
    const std::string uuid = a.substr(kAt, kLen);
    std::memset(a.data() + kAt, '0', kLen);
    const XXH128_hash_t h = XXH3_128bits(a.data(), a.size());
    const std::string hex = fmt::format("{:016x}{:016x}", h.high64, h.low64);
    EXPECT_EQ(uuid, hex.substr(0, 8) + "-" + hex.substr(8, 4) + "-" + hex.substr(12, 4) + "-" + hex.substr(16, 4) +
                        "-" + hex.substr(20, 12));
    ParticleFrame q = p;
    q.vx[123456] += 1.f;
    writeParticleCache(dir / "c.vdb", q, 0.04f, CacheMetadata{});
    EXPECT_NE(bytes(dir / "c.vdb").substr(kAt, kLen), uuid);
    fs::remove_all(dir);
}

// Also with several compressed pages per attribute: a cut anywhere, or a
// changed byte, is an error, never a wrong frame (OpenVDB alone read a file
// one byte short without complaint; the content hash in the header catches it).
TEST(ParticleCache, TruncatedOrMissingFileIsAnError) {
    const fs::path dir = tempDir("trunc");
    writeParticleCache(dir / "t.vdb", sample(200, false), 0.04f, CacheMetadata{});
    const auto size = fs::file_size(dir / "t.vdb");
    fs::resize_file(dir / "t.vdb", size / 2);
    EXPECT_THROW(readParticleCache(dir / "t.vdb"), IoError);
    writeParticleCache(dir / "big.vdb", sample(300000, true), 0.04f, CacheMetadata{});
    const auto big = fs::file_size(dir / "big.vdb");
    ASSERT_GT(big, std::uintmax_t(1) << 20);
    for (double f : {0.05, 0.3, 0.5, 0.7, 0.9, 0.99}) {
        fs::copy_file(dir / "big.vdb", dir / "cut.vdb", fs::copy_options::overwrite_existing);
        fs::resize_file(dir / "cut.vdb", std::uintmax_t(double(big) * f));
        EXPECT_THROW(readParticleCache(dir / "cut.vdb"), IoError) << "cut at " << f;
    }
    for (std::uintmax_t less : {1, 16, 4096}) {
        fs::copy_file(dir / "big.vdb", dir / "cut.vdb", fs::copy_options::overwrite_existing);
        fs::resize_file(dir / "cut.vdb", big - less);
        EXPECT_THROW(readParticleCache(dir / "cut.vdb"), IoError) << "cut " << less << " bytes short";
    }
    {  // one byte changed in the middle (a bad copy): refused too
        std::fstream f(dir / "big.vdb", std::ios::in | std::ios::out | std::ios::binary);
        f.seekg(std::streamoff(big / 2));
        const char c = char(f.get());
        f.seekp(std::streamoff(big / 2));
        f.put(char(c ^ 0x10));
    }
    EXPECT_THROW(readParticleCache(dir / "big.vdb"), IoError);
    EXPECT_THROW(readParticleCache(dir / "missing.vdb"), IoError);
    fs::remove_all(dir);
}

TEST(ParticleCache, UnwritableTargetIsAnErrorAndLeavesNothing) {
    // A regular file where the cache folder should be: fails even as root.
    const fs::path dir = tempDir("ro");
    std::ofstream(dir / "blocker") << "x";
    EXPECT_THROW(writeParticleCache(dir / "blocker" / "x.vdb", sample(10, false), 0.04f, CacheMetadata{}), IoError);
    std::size_t files = 0;
    for (const auto& e : fs::directory_iterator(dir)) files += e.path().filename() != "blocker";
    EXPECT_EQ(files, 0u);
    fs::remove_all(dir);
}

// Emitter lifetimes reach the cache as `life_left` (seconds, -1 = forever),
// only when the frame has death times, and read back as death times.
TEST(ParticleCache, LifeLeftOnlyWithLifetimesAndRoundTrips) {
    const fs::path d = tempDir("life");
    ParticleFrame p = sample(50, false);
    p.timeSeconds = 2.0;
    writeParticleCache(d / "plain.vdb", p, 0.05f, CacheMetadata{});
    EXPECT_TRUE(readParticleCache(d / "plain.vdb").death.empty());
    p.death.resize(p.size());
    for (std::size_t i = 0; i < p.size(); ++i)
        p.death[i] = i % 5 == 0 ? std::numeric_limits<float>::infinity() : 2.0f + 0.01f * float(i);
    CacheMetadata meta;
    meta.timeSeconds = 2.0;
    writeParticleCache(d / "life.vdb", p, 0.05f, meta);
    const ParticleFrame q = readParticleCache(d / "life.vdb");
    ASSERT_EQ(q.death.size(), p.size());
    std::map<uint32_t, float> byId;
    for (std::size_t i = 0; i < p.size(); ++i) byId[p.id[i]] = p.death[i];
    for (std::size_t i = 0; i < q.size(); ++i) {
        const float want = byId.at(q.id[i]);
        if (std::isinf(want)) EXPECT_TRUE(std::isinf(q.death[i]));
        else EXPECT_NEAR(q.death[i], want, 1e-6f);
    }
    fs::remove_all(d);
}
