/// @file progress.h
/// @brief Progress for long work: a redrawn bar with ETA on a terminal, one
/// plain line per item otherwise (farm logs), nothing with --quiet.
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace sphfx {

class Progress {
public:
    enum class Mode { Auto, Quiet };
    Progress(std::string stage, int total, Mode mode = Mode::Auto);
    /// Report item `done` (1-based) of total with a detail string.
    void update(int done, const std::string& detail);
    void finish();

private:
    std::string stage_;
    int total_;
    bool tty_, quiet_;
    std::chrono::steady_clock::time_point start_;
};

/// "1:23" / "1:02:03".
std::string formatDuration(double seconds);

} // namespace sphfx
