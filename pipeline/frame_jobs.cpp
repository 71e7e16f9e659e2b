#include "frame_jobs.h"

#include "atomic_file.h"
#include "errors.h"
#include "frame_range.h"

#include <fmt/format.h>

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <set>
#include <stdexcept>
#include <utility>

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

namespace {
std::string errnoText() { return std::strerror(errno); }

/// The log locked against the other processes appending to it (a stage's
/// farm tasks) while one cuts off a line or appends: an unfinished line
/// cut off by one must not take another's record written meanwhile.
class Locked {
public:
    explicit Locked(int fd) : fd_(fd) {
        while (::flock(fd_, LOCK_EX) != 0 && errno == EINTR) {
        }
    }
    ~Locked() { ::flock(fd_, LOCK_UN); }
    Locked(const Locked&) = delete;
    Locked& operator=(const Locked&) = delete;

private:
    int fd_;
};
} // namespace

FrameLog::FrameLog(const std::filesystem::path& path, const std::string& what) : path_(path) {
    std::error_code ec;
    std::filesystem::create_directories(path.parent_path(), ec);
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd_ < 0) throw IoError(fmt::format("{}: cannot write the {} ({})", path.string(), what, errnoText()));
    // A last line without its newline is a record cut short: cut it off.
    std::string error;
    {
        const Locked lock(fd_);
        const off_t size = ::lseek(fd_, 0, SEEK_END);
        off_t end = std::max<off_t>(size, 0);
        char buf[4096];
        while (end > 0) {
            const off_t from = std::max<off_t>(0, end - off_t(sizeof buf));
            const ssize_t got = ::pread(fd_, buf, std::size_t(end - from), from);
            if (got != end - from) {
                error = fmt::format("{}: cannot read the {} ({})", path.string(), what, errnoText());
                break;
            }
            if (const char* nl = static_cast<const char*>(::memrchr(buf, '\n', std::size_t(got)))) {
                end = from + (nl - buf) + 1;
                break;
            }
            end = from;
        }
        if (error.empty() && size > 0 && end != size && ::ftruncate(fd_, end) != 0)
            error = fmt::format("{}: cannot cut off the {}'s last, unfinished line ({})", path.string(), what,
                                errnoText());
    }
    if (!error.empty()) {
        ::close(fd_);
        fd_ = -1;
        throw IoError(error);
    }
}

FrameLog::FrameLog(FrameLog&& other) noexcept : path_(std::move(other.path_)), fd_(std::exchange(other.fd_, -1)) {}

FrameLog& FrameLog::operator=(FrameLog&& other) noexcept {
    if (this != &other) {
        if (fd_ >= 0) ::close(fd_);
        path_ = std::move(other.path_);
        fd_ = std::exchange(other.fd_, -1);
    }
    return *this;
}

FrameLog::~FrameLog() {
    if (fd_ >= 0) ::close(fd_);
}

void FrameLog::append(const std::string& record, int frame, bool verbose) {
    if (fd_ < 0) throw std::logic_error("FrameLog::append: no log open");
    if (verbose) fmt::print(stderr, "{}\n", record);
    const std::string line = record + '\n';
    const Locked lock(fd_);
    const off_t before = ::lseek(fd_, 0, SEEK_END);
    std::size_t done = 0;
    while (done < line.size()) {
        const ssize_t w = ::write(fd_, line.data() + done, line.size() - done);
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) {
            const std::string why = w < 0 ? errnoText() : "nothing written";
            // Cut the part written back off (if it cannot be, the next open
            // cuts it off: it is the last line). The lock keeps the other
            // appenders out, so the file ends with it; checked all the same.
            struct stat st {};
            if (before >= 0 && ::fstat(fd_, &st) == 0 && st.st_size == before + off_t(done))
                [[maybe_unused]] const int cut = ::ftruncate(fd_, before);
            throw IoError(frame >= 0 ? fmt::format("frame {}: cannot append to the log {} ({})", frame, path_.string(), why)
                                     : fmt::format("{}: cannot append to the log ({})", path_.string(), why));
        }
        done += std::size_t(w);
    }
}

FrameOutputs::~FrameOutputs() {
    if (kept_) return;
    std::error_code ec;  // a file that cannot be removed is no worse than before
    for (const auto& f : files_) std::filesystem::remove(f, ec);
    if (!manifest_.empty()) std::filesystem::remove(manifest_, ec);
}

void FrameOutputs::writeManifest(const std::filesystem::path& manifest, const std::string& text) {
    writeTextAtomically(manifest, text);
    manifest_ = manifest;
}

void FrameOutputs::record(FrameLog& log, int frame, const std::string& record, bool verbose) {
    log.append(record, frame, verbose);
    kept_ = true;
}

} // namespace sphfx
