/// @file frame_jobs.h
/// @brief What the per-frame stages (sim, surface, preview) share: the
/// frames asked for, a frame's output files kept or removed as one, and one
/// log record per frame.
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
/// The files one frame of a stage writes, kept or removed as one: on disk a
/// frame is done (a manifest names every file it wrote) or absent, never a
/// file no manifest names that a renderer would read. Each output is
/// recorded once it is written (atomically); commit() writes the manifest
/// last. Until commit() succeeds the destructor removes every recorded
/// output, whatever stopped the frame (a full disk, an error, an exception).
class FrameOutputs {
public:
    FrameOutputs() = default;
    FrameOutputs(const FrameOutputs&) = delete;
    FrameOutputs& operator=(const FrameOutputs&) = delete;
    ~FrameOutputs();

    /// `file` was written for this frame.
    void written(const std::filesystem::path& file) { files_.push_back(file); }
    /// Write the frame's manifest (IoError when it cannot be written: the
    /// outputs are then removed as the frame unwinds).
    void commit(const std::filesystem::path& manifest, const std::string& text);

private:
    std::vector<std::filesystem::path> files_;
    bool committed_ = false;
};

void appendFrameRecord(std::ofstream& log, const std::filesystem::path& logPath, int frame, const std::string& record,
                       bool verbose);

} // namespace sphfx
