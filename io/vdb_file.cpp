#include "vdb_file.h"

#include "errors.h"
#include "vdb_uuid.h"

#include <openvdb/io/Archive.h>

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <fstream>

namespace sphfx {

namespace {
/// Archive's stream writer is protected; io::File calls it on a stream of
/// its own (seekable: the grid offsets are filled in), this on ours.
class StreamArchive : public openvdb::io::Archive {
public:
    void writeTo(std::ostream& os, const openvdb::GridCPtrVec& grids) const {
        Archive::write(os, grids, /*seekable=*/true);
    }
};
} // namespace

void writeVdbFile(const std::filesystem::path& path, const openvdb::GridCPtrVec& grids) {
    std::ofstream os(path, std::ios::out | std::ios::binary | std::ios::trunc);
    if (!os) throw IoError(fmt::format("{}: cannot create ({})", path.string(), std::strerror(errno)));
    errno = 0;
    StreamArchive().writeTo(os, grids);
    os.flush();
    if (!os) throw IoError(fmt::format("{}: write failed ({})", path.string(), errno ? std::strerror(errno) : "stream error"));
    os.close();
    if (os.fail()) throw IoError(fmt::format("{}: close failed ({})", path.string(), errno ? std::strerror(errno) : "stream error"));
    stampContentUuid(path);
}

} // namespace sphfx
