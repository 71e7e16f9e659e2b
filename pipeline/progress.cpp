#include "progress.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <unistd.h>

namespace sphfx {

std::string formatDuration(double s) {
    if (!(s >= 0) || s > 1e8) return "--:--";
    const long t = long(s + 0.5);
    if (t >= 3600) return fmt::format("{}:{:02d}:{:02d}", t / 3600, (t / 60) % 60, t % 60);
    return fmt::format("{}:{:02d}", t / 60, t % 60);
}

Progress::Progress(std::string stage, int total, Mode mode)
    : stage_(std::move(stage)), total_(total), tty_(::isatty(STDERR_FILENO) != 0), quiet_(mode == Mode::Quiet),
      start_(std::chrono::steady_clock::now()), lastWithin_(start_) {
    withinInterval_ = tty_ ? 0.5 : 30.0;
    // Farm logs: SPHFX_PROGRESS_SECONDS sets the interval of the lines within an item.
    if (const char* e = std::getenv("SPHFX_PROGRESS_SECONDS")) {
        char* end = nullptr;
        const double v = std::strtod(e, &end);
        if (end != e && v >= 0 && std::isfinite(v)) withinInterval_ = v;
    }
}

double etaSeconds(double elapsed, double done, int total, int unpacedItems, double unpacedSeconds) {
    const double work = done - unpacedItems, seconds = elapsed - unpacedSeconds;
    return work > 0 ? seconds / work * (total - done) : -1;
}

void Progress::update(int done, const std::string& detail, bool paced) {
    const double now = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (!paced) {
        ++unpacedItems_;
        unpacedSeconds_ += now - lastItemEnd_;
    }
    lastItemEnd_ = now;
    if (quiet_) return;
    draw(double(done), fmt::format("{}/{} {}", done, total_, detail));
    lastWithin_ = std::chrono::steady_clock::now();
}

void Progress::within(int done, double fraction, const std::function<std::string()>& detail) {
    if (quiet_) return;
    const auto now = std::chrono::steady_clock::now();
    if (std::chrono::duration<double>(now - lastWithin_).count() < withinInterval_) return;
    lastWithin_ = now;
    fraction = std::clamp(fraction, 0.0, 1.0);
    draw(done + fraction, fmt::format("{}/{} ({:.0f} % of the next) {}", done, total_, 100 * fraction, detail()));
}

void Progress::draw(double done, const std::string& detail) {
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    // (The sim stage's first frame, written in a second before minutes of
    // substeps per frame, counted as a frame done: an ETA of 0:57 where 9
    // minutes were left, the 10M shot's second frame at 11 %.)
    const double eta = etaSeconds(el, done, total_, unpacedItems_, unpacedSeconds_);
    if (tty_) {
        const int width = 24;
        const int fill = total_ > 0 ? int(width * done / total_) : width;
        std::string bar(std::size_t(std::clamp(fill, 0, width)), '#');
        bar.resize(width, '.');
        std::fprintf(stderr, "\r\033[K[%s] %s %s | elapsed %s ETA %s", stage_.c_str(), bar.c_str(), detail.c_str(),
                     formatDuration(el).c_str(), formatDuration(eta).c_str());
    } else {
        std::fprintf(stderr, "[%s] %s elapsed %s ETA %s\n", stage_.c_str(), detail.c_str(), formatDuration(el).c_str(),
                     formatDuration(eta).c_str());
    }
    std::fflush(stderr);
}

void Progress::finish() {
    if (!quiet_ && tty_) std::fprintf(stderr, "\n");
}

} // namespace sphfx
