#include "frame_jobs.h"

#include "atomic_file.h"
#include "errors.h"
#include "frame_range.h"

#include <fmt/format.h>

#include <algorithm>
#include <set>

namespace sphfx {

std::vector<int> requestedFrames(const Shot& shot, const std::optional<std::vector<int>>& frames) {
    if (!frames) return shot.frames;
    const std::set<int> inShot(shot.frames.begin(), shot.frames.end());
    for (int f : *frames)
        if (!inShot.count(f)) {
            // Name the shot's frames the request spans (a shot of 1-72x2
            // asked for 1-5: 1,3,5), or say there are none.
            const auto [lo, hi] = std::minmax_element(frames->begin(), frames->end());
            std::vector<int> within;
            for (int g : shot.frames)
                if (g >= *lo && g <= *hi) within.push_back(g);
            const std::string hint = within.empty()
                                         ? fmt::format("; none of its frames is in {}-{}", *lo, *hi)
                                         : fmt::format("; its frames in {}-{} are {}", *lo, *hi, formatFrameList(within));
            throw ShotError(fmt::format("--frames: frame {} is not in the shot's range {} ({}){}", f, shot.framesText,
                                        shot.file.string(), hint));
        }
    return *frames;
}

FrameOutputs::~FrameOutputs() {
    if (committed_) return;
    std::error_code ec;  // a file that cannot be removed is no worse than before
    for (const auto& f : files_) std::filesystem::remove(f, ec);
}

void FrameOutputs::commit(const std::filesystem::path& manifest, const std::string& text) {
    writeTextAtomically(manifest, text);
    committed_ = true;
}

void appendFrameRecord(std::ofstream& log, const std::filesystem::path& logPath, int frame, const std::string& record,
                       bool verbose) {
    log << record << '\n';
    if (verbose) fmt::print(stderr, "{}\n", record);
    log.flush();
    if (!log) throw IoError(fmt::format("frame {}: cannot append to the log {} (disk full?)", frame, logPath.string()));
}

} // namespace sphfx
