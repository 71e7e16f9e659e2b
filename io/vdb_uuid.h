/// @file vdb_uuid.h
/// @brief OpenVDB writes a random UUID into every file header, so the same
/// grids written twice differ in 36 bytes. We replace it by a UUID derived
/// from the file's content (xxHash of everything but those bytes): the same
/// frame gives bitwise the same file, which resume and manifests rely on.
/// Readers use the UUID only to tell files apart, which a content UUID does.
#pragma once

#include <filesystem>

namespace sphfx {

/// Rewrite the header UUID of a VDB file in place. Throws IoError if the
/// file is not a VDB file.
void stampContentUuid(const std::filesystem::path& vdbFile);

/// Whether the header UUID of a VDB file is its content UUID: false for a
/// file cut short or changed after it was stamped (or written by another
/// program, whose UUID is random). Throws IoError if the file cannot be read
/// or is not a VDB file.
bool hasContentUuid(const std::filesystem::path& vdbFile);

} // namespace sphfx
