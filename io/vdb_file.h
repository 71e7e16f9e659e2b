/// @file vdb_file.h
/// @brief Writing a VDB file so that a failed write is an error. OpenVDB's
/// `io::File::write` opens its own stream and never looks at it again: on a
/// full disk it wrote a cut-short particle cache, which the atomic rename
/// then put in place under the frame's name (Houdini and `sphfx surface`:
/// "cannot read particle cache (KeyError: Map)"). Included only by the
/// translation units that already include OpenVDB.
#pragma once

#include <openvdb/Grid.h>

#include <filesystem>

namespace sphfx {

/// Write the grids to `path` as `io::File::write` does (a seekable archive,
/// the same bytes), through a stream this checks after flushing and
/// closing, then stamp the content UUID (vdb_uuid.h). Throws IoError naming
/// the file and the system's reason (errno) when any of it fails.
void writeVdbFile(const std::filesystem::path& path, const openvdb::GridCPtrVec& grids);

} // namespace sphfx
