/// @file content_hash.h
/// @brief Content hashes (xxHash64) for manifests, parameter hashes and
/// checkpoint checksums.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

namespace sphfx {

/// xxHash64 of a file's bytes (IoError if unreadable).
uint64_t hashFile(const std::filesystem::path& path);
uint64_t hashString(const std::string& s);
uint64_t hashBytes(const void* data, std::size_t n);
std::string hex64(uint64_t v);

} // namespace sphfx
