#include "progress.h"

#include <fmt/format.h>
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
      start_(std::chrono::steady_clock::now()) {}

void Progress::update(int done, const std::string& detail) {
    if (quiet_) return;
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const double eta = done > 0 ? el / done * (total_ - done) : -1;
    if (tty_) {
        const int width = 24;
        const int fill = total_ > 0 ? width * done / total_ : width;
        std::string bar(std::size_t(fill), '#');
        bar.resize(width, '.');
        std::fprintf(stderr, "\r\033[K[%s] %s %d/%d %s | elapsed %s ETA %s", stage_.c_str(), bar.c_str(), done,
                     total_, detail.c_str(), formatDuration(el).c_str(), formatDuration(eta).c_str());
    } else {
        std::fprintf(stderr, "[%s] %d/%d %s elapsed %s ETA %s\n", stage_.c_str(), done, total_, detail.c_str(),
                     formatDuration(el).c_str(), formatDuration(eta).c_str());
    }
    std::fflush(stderr);
}

void Progress::finish() {
    if (!quiet_ && tty_) std::fprintf(stderr, "\n");
}

} // namespace sphfx
