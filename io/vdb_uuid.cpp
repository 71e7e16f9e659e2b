#include "vdb_uuid.h"

#include "errors.h"

#include <xxhash.h>

#include <cstring>
#include <fmt/format.h>
#include <fstream>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace sphfx {

namespace {
constexpr std::size_t kAt = 8 + 4 + 4 + 4 + 1, kLen = 36;  // the header's UUID: offset and length

/// The content UUID of the stream's bytes (from the start) and the UUID in
/// its header. Header: int64 magic, uint32 file version, uint32 x2 library
/// version, char has-grid-offsets, then the UUID as 36 ASCII characters.
/// The hash streams over blocks (XXH3's streaming form gives the one-shot
/// value): a frame's file is not held in memory, and block reads cost a
/// fraction of a character-by-character copy (0.6 s of CPU for a 64 MB
/// surface file before).
std::pair<std::string, std::string> uuids(std::istream& f, const std::filesystem::path& path) {
    std::vector<char> block(std::size_t(1) << 20);
    std::unique_ptr<XXH3_state_t, decltype(&XXH3_freeState)> st(XXH3_createState(), &XXH3_freeState);
    if (!st || XXH3_128bits_reset(st.get()) != XXH_OK) throw IoError("xxHash: cannot create a hash state");
    std::string header;
    while (f) {
        f.read(block.data(), std::streamsize(block.size()));
        const std::size_t got = std::size_t(f.gcount());
        if (header.empty()) {
            const char magic[4] = {' ', 'B', 'D', 'V'};
            if (got < kAt + kLen || std::memcmp(block.data(), magic, 4) != 0 || block[kAt + 8] != '-')
                throw IoError(fmt::format("{}: not an OpenVDB file", path.string()));
            header.assign(block.data() + kAt, kLen);
            std::memset(block.data() + kAt, '0', kLen);
        }
        if (got > 0) XXH3_128bits_update(st.get(), block.data(), got);
    }
    if (f.bad()) throw IoError(fmt::format("{}: cannot read", path.string()));
    if (header.empty()) throw IoError(fmt::format("{}: not an OpenVDB file", path.string()));
    const XXH128_hash_t h = XXH3_128bits_digest(st.get());
    const std::string hex = fmt::format("{:016x}{:016x}", h.high64, h.low64);
    return {hex.substr(0, 8) + "-" + hex.substr(8, 4) + "-" + hex.substr(12, 4) + "-" + hex.substr(16, 4) + "-" +
                hex.substr(20, 12),
            header};
}
} // namespace

void stampContentUuid(const std::filesystem::path& path) {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    if (!f) throw IoError(fmt::format("{}: cannot open to stamp", path.string()));
    const std::string uuid = uuids(f, path).first;
    f.clear();
    f.seekp(std::streamoff(kAt));
    f.write(uuid.data(), std::streamsize(kLen));
    f.flush();
    if (!f) throw IoError(fmt::format("{}: cannot stamp UUID", path.string()));
}

bool hasContentUuid(const std::filesystem::path& path) {
    std::ifstream f(path, std::ios::binary);
    if (!f) throw IoError(fmt::format("{}: cannot open", path.string()));
    const auto [content, header] = uuids(f, path);
    return content == header;
}

} // namespace sphfx
