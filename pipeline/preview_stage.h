/// @file preview_stage.h
/// @brief `sphfx preview`: one PNG per frame (the surface where it is up to
/// date, else the particles coloured by speed; colliders, floor and domain
/// edges for context; frame, time and scale written on the image), a
/// contact sheet of the range and, when ffmpeg is installed, an mp4.
///
/// Frames are jobs like the other stages: each has a manifest naming the
/// preview parameters, the source it was drawn from and that source's
/// content; an up-to-date frame is skipped, a frame is locked while drawn.
/// The contact sheet and the movie are made once every frame of the shot's
/// range has its image (so the farm task that finishes last makes them).
#pragma once

#include "render.h"
#include "shot.h"

#include <optional>
#include <string>
#include <vector>

namespace sphfx {

struct PreviewStageOptions {
    std::optional<std::vector<int>> frames;
    bool quiet = false;
    bool force = false;
    bool verbose = false;
    bool movie = true;  ///< make the mp4 when ffmpeg is on the PATH
};

struct PreviewStageResult {
    int framesWritten = 0;
    int framesUpToDate = 0;
    double seconds = 0;
    double renderSeconds = 0;     ///< drawing only, summed over the frames written
    double peakRssBytes = 0;
    std::string contactSheet;     ///< path, empty when not (yet) made
    std::string movie;            ///< path, empty when not made
    std::string note;             ///< why the sheet or movie was not made
};

/// Hash of the preview keys, the surfacing and simulation hashes (colliders
/// and the domain are drawn) and the program version.
uint64_t previewParamsHash(const Shot& shot);
bool previewFrameUpToDate(const Shot& shot, int frame, uint64_t paramsHash);

/// The camera the shot's preview block gives (default: framed on previewStage).
Camera previewCamera(const Shot& shot);
/// "Up" for the shot: against gravity, +y without gravity.
Vec3f shotUp(const Shot& shot);

/// Where the contact sheet and the movie go: beside the frame images.
std::filesystem::path contactSheetPath(const Shot& shot);
std::filesystem::path moviePath(const Shot& shot);

PreviewStageResult runPreviewStage(const Shot& shot, const PreviewStageOptions& opt);

} // namespace sphfx
