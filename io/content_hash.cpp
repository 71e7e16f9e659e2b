#include "content_hash.h"

#include "errors.h"

#include <fmt/format.h>
#include <xxhash.h>

#include <cstdio>
#include <vector>

namespace sphfx {

namespace fs = std::filesystem;

uint64_t hashBytes(const void* data, std::size_t n) { return XXH64(data, n, 0); }

uint64_t hashString(const std::string& s) { return XXH64(s.data(), s.size(), 0); }

std::string hex64(uint64_t v) { return fmt::format("{:016x}", v); }

uint64_t hashFile(const fs::path& path) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) throw IoError(fmt::format("{}: cannot read", path.string()));
    XXH64_state_t* st = XXH64_createState();
    XXH64_reset(st, 0);
    std::vector<char> buf(1 << 20);
    std::size_t n;
    while ((n = std::fread(buf.data(), 1, buf.size(), f)) > 0) XXH64_update(st, buf.data(), n);
    const bool err = std::ferror(f);
    std::fclose(f);
    const uint64_t h = XXH64_digest(st);
    XXH64_freeState(st);
    if (err) throw IoError(fmt::format("{}: read error", path.string()));
    return h;
}

} // namespace sphfx
