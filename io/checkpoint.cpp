#include "checkpoint.h"

#include "atomic_file.h"
#include "content_hash.h"
#include "errors.h"

#include <xxhash.h>

#include <cstdio>
#include <cstring>
#include <fmt/format.h>
#include <fstream>
#include <vector>

namespace sphfx {

namespace fs = std::filesystem;

namespace {
constexpr char kMagic[8] = {'S', 'P', 'H', 'F', 'X', 'C', 'K', '3'};  // 2: + death times, 3: + solver state

template <class T>
void put(std::string& b, const T& v) {
    b.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
template <class T>
void putArray(std::string& b, const std::vector<T>& v) {
    put(b, uint64_t(v.size()));
    if (!v.empty()) b.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}
struct Reader {
    const std::string& b;
    std::size_t at;
    const fs::path& path;
    template <class T>
    T get() {
        if (at + sizeof(T) > b.size()) throw IoError(fmt::format("{}: checkpoint truncated", path.string()));
        T v;
        std::memcpy(&v, b.data() + at, sizeof(T));
        at += sizeof(T);
        return v;
    }
    template <class T>
    void getArray(std::vector<T>& v, uint64_t expect) {
        const uint64_t n = get<uint64_t>();
        if (n != expect && !(n == 0 && expect != 0))
            throw IoError(fmt::format("{}: checkpoint arrays disagree in length", path.string()));
        if (at + n * sizeof(T) > b.size()) throw IoError(fmt::format("{}: checkpoint truncated", path.string()));
        v.resize(n);
        if (n) std::memcpy(v.data(), b.data() + at, n * sizeof(T));  // an empty vector's data() may be null
        at += n * sizeof(T);
    }
};
} // namespace

void writeCheckpoint(const fs::path& path, const SimCheckpoint& c) {
    const ParticleFrame& p = c.particles;
    std::string b;
    b.append(kMagic, sizeof kMagic);
    put(b, int32_t(p.frame));
    put(b, p.timeSeconds);
    put(b, c.nextId);
    put(b, c.paramsHash);
    put(b, uint64_t(p.size()));
    for (const auto* a : {&p.px, &p.py, &p.pz, &p.vx, &p.vy, &p.vz}) putArray(b, *a);
    putArray(b, p.id);
    putArray(b, p.fluid);
    putArray(b, p.death);
    put(b, uint32_t(p.state.size()));
    for (const auto& a : p.state) putArray(b, a);
    put(b, XXH64(b.data(), b.size(), 0));
    writeTextAtomically(path, b);
}

SimCheckpoint readCheckpoint(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(fmt::format("{}: cannot open checkpoint", path.string()));
    const std::string b((std::istreambuf_iterator<char>(in)), {});
    if (b.size() < sizeof kMagic + 8 || std::memcmp(b.data(), kMagic, sizeof kMagic) != 0)
        throw IoError(fmt::format("{}: not an sphfx checkpoint", path.string()));
    uint64_t stored;
    std::memcpy(&stored, b.data() + b.size() - 8, 8);
    if (XXH64(b.data(), b.size() - 8, 0) != stored)
        throw IoError(fmt::format("{}: checkpoint checksum mismatch (truncated or corrupt)", path.string()));
    Reader r{b, sizeof kMagic, path};
    SimCheckpoint c;
    ParticleFrame& p = c.particles;
    p.frame = r.get<int32_t>();
    p.timeSeconds = r.get<double>();
    c.nextId = r.get<uint32_t>();
    c.paramsHash = r.get<uint64_t>();
    const uint64_t n = r.get<uint64_t>();
    for (auto* a : {&p.px, &p.py, &p.pz, &p.vx, &p.vy, &p.vz}) r.getArray(*a, n);
    r.getArray(p.id, n);
    r.getArray(p.fluid, n);
    r.getArray(p.death, n);
    const uint32_t states = r.get<uint32_t>();
    if (states > 64) throw IoError(fmt::format("{}: checkpoint holds {} solver state arrays (corrupt)", path.string(), states));
    p.state.resize(states);
    for (auto& a : p.state) {
        r.getArray(a, n);
        if (a.size() != n) throw IoError(fmt::format("{}: checkpoint solver state has the wrong length", path.string()));
    }
    p.density.assign(n, 0.f);
    return c;
}

} // namespace sphfx
