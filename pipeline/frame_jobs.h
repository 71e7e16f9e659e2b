/// @file frame_jobs.h
/// @brief What the per-frame stages (sim, surface, preview) share: the
/// frames asked for, a frame's outputs, manifest and log record kept or
/// removed as one, and the logs whose every line is a whole record.
#pragma once

#include "shot.h"

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace sphfx {

/// `--frames` (each must be in the shot's range: ShotError otherwise) or the shot's frames.
std::vector<int> requestedFrames(const Shot& shot, const std::optional<std::vector<int>>& frames);

/// A stage's JSON-lines log (one record per line; a stage's farm tasks
/// append to one log). A record is written whole or not at all: a write
/// that fails (a full disk) is cut back off and is an IoError naming the
/// log, and a last line left cut short by an earlier run (killed while
/// writing it) is removed when the log is opened, so every line parses.
class FrameLog {
public:
    FrameLog() = default;
    /// Open (create, with its folder) `path` for appending; IoError naming
    /// it as `what` ("surfacing log") if it cannot be.
    FrameLog(const std::filesystem::path& path, const std::string& what);
    FrameLog(FrameLog&& other) noexcept;
    FrameLog& operator=(FrameLog&& other) noexcept;
    FrameLog(const FrameLog&) = delete;
    FrameLog& operator=(const FrameLog&) = delete;
    ~FrameLog();

    /// Append `record` and a newline (`frame` >= 0 names the frame in the
    /// error); with `verbose` also to stderr.
    void append(const std::string& record, int frame = -1, bool verbose = false);

private:
    std::filesystem::path path_;
    int fd_ = -1;
};

/// The files one frame of a stage writes, kept or removed as one: on disk a
/// frame is done (its outputs, a manifest naming them and its log record)
/// or absent, never a file no manifest names that a renderer would read,
/// nor a done frame the log does not record. Each output is recorded once
/// it is written (atomically); writeManifest() writes the manifest, and
/// record() appends the frame's log line last. Until record() succeeds the
/// destructor removes every output and the manifest, whatever stopped the
/// frame (a full disk, an error, an exception).
class FrameOutputs {
public:
    FrameOutputs() = default;
    FrameOutputs(const FrameOutputs&) = delete;
    FrameOutputs& operator=(const FrameOutputs&) = delete;
    ~FrameOutputs();

    /// `file` was written for this frame.
    void written(const std::filesystem::path& file) { files_.push_back(file); }
    /// Write the frame's manifest (IoError when it cannot be written).
    void writeManifest(const std::filesystem::path& manifest, const std::string& text);
    /// Append the frame's record to `log`: from then on the frame is kept.
    void record(FrameLog& log, int frame, const std::string& record, bool verbose);

private:
    std::vector<std::filesystem::path> files_;
    std::filesystem::path manifest_;
    bool kept_ = false;
};

} // namespace sphfx
