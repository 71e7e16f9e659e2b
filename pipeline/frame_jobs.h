/// @file frame_jobs.h
/// @brief What the per-frame stages (sim, surface, preview) share: the
/// frames asked for, and one log record per frame, flushed before the frame
/// counts as done.
#pragma once

#include "shot.h"

#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

namespace sphfx {

/// `--frames` (each must be in the shot's range: ShotError otherwise) or the shot's frames.
std::vector<int> requestedFrames(const Shot& shot, const std::optional<std::vector<int>>& frames);

/// Append one JSON line for `frame` to `log` and flush it (IoError naming the
/// log when it cannot be written: disk full); with `verbose` also to stderr.
void appendFrameRecord(std::ofstream& log, const std::filesystem::path& logPath, int frame, const std::string& record,
                       bool verbose);

} // namespace sphfx
