#include "frame_jobs.h"

#include "errors.h"

#include <fmt/format.h>

#include <set>

namespace sphfx {

std::vector<int> requestedFrames(const Shot& shot, const std::optional<std::vector<int>>& frames) {
    if (!frames) return shot.frames;
    const std::set<int> inShot(shot.frames.begin(), shot.frames.end());
    for (int f : *frames)
        if (!inShot.count(f))
            throw ShotError(fmt::format("--frames: frame {} is not in the shot's range {} ({})", f, shot.framesText,
                                        shot.file.string()));
    return *frames;
}

void appendFrameRecord(std::ofstream& log, const std::filesystem::path& logPath, int frame, const std::string& record,
                       bool verbose) {
    log << record << '\n';
    if (verbose) fmt::print(stderr, "{}\n", record);
    log.flush();
    if (!log) throw IoError(fmt::format("frame {}: cannot append to the log {} (disk full?)", frame, logPath.string()));
}

} // namespace sphfx
