#include "vdb_uuid.h"

#include "errors.h"

#include <xxhash.h>

#include <cstring>
#include <fmt/format.h>
#include <fstream>
#include <string>

namespace sphfx {

void stampContentUuid(const std::filesystem::path& path) {
    // Header: int64 magic, uint32 file version, uint32 x2 library version,
    // char has-grid-offsets, then the UUID as 36 ASCII characters.
    constexpr std::size_t kAt = 8 + 4 + 4 + 4 + 1, kLen = 36;
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    if (!f) throw IoError(fmt::format("{}: cannot open to stamp", path.string()));
    std::string b((std::istreambuf_iterator<char>(f)), {});
    const char magic[4] = {' ', 'B', 'D', 'V'};
    if (b.size() < kAt + kLen || std::memcmp(b.data(), magic, 4) != 0 || b[kAt + 8] != '-')
        throw IoError(fmt::format("{}: not an OpenVDB file", path.string()));
    std::memset(b.data() + kAt, '0', kLen);
    const XXH128_hash_t h = XXH3_128bits(b.data(), b.size());
    const std::string hex = fmt::format("{:016x}{:016x}", h.high64, h.low64);
    const std::string uuid = hex.substr(0, 8) + "-" + hex.substr(8, 4) + "-" + hex.substr(12, 4) + "-" +
                             hex.substr(16, 4) + "-" + hex.substr(20, 12);
    f.clear();
    f.seekp(std::streamoff(kAt));
    f.write(uuid.data(), std::streamsize(kLen));
    f.flush();
    if (!f) throw IoError(fmt::format("{}: cannot stamp UUID", path.string()));
}

} // namespace sphfx
