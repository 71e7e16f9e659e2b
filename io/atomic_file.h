/// @file atomic_file.h
/// @brief Never a half-written frame: write to a temporary name in the target
/// folder, flush it to disk, then rename over the final name.
#pragma once

#include <filesystem>
#include <functional>
#include <string>

namespace sphfx {

/// Temporary name next to `target` (same folder, so rename is atomic):
/// ".<name>.tmp.<pid>". Outputs never match a shot's frame patterns.
std::filesystem::path temporaryPathFor(const std::filesystem::path& target);

/// Create the parent folder, call `write(tmp)` to produce the file at the
/// temporary path, fsync it, rename it onto `target`, fsync the folder.
/// On any failure the temporary is removed, `target` is untouched, and
/// IoError is thrown naming the file and the reason.
void writeFileAtomically(const std::filesystem::path& target,
                         const std::function<void(const std::filesystem::path& tmp)>& write);

/// Remove temporaries in `dir` (named as temporaryPathFor does) whose
/// writer process is gone: what a killed run leaves. Live writers' files
/// (another frame being surfaced right now) are kept. Returns how many.
std::size_t removeStaleTemporaries(const std::filesystem::path& dir);

/// Same for text content.
void writeTextAtomically(const std::filesystem::path& target, const std::string& text);

} // namespace sphfx
