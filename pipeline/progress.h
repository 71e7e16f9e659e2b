/// @file progress.h
/// @brief Progress for long work: a redrawn bar with ETA on a terminal, one
/// plain line per item otherwise (farm logs), nothing with --quiet.
#pragma once

#include <chrono>
#include <cstdio>
#include <functional>
#include <string>

namespace sphfx {

class Progress {
public:
    enum class Mode { Auto, Quiet };
    Progress(std::string stage, int total, Mode mode = Mode::Auto);
    /// Report item `done` (1-based) of total with a detail string. An item
    /// that did not cost what the others do (`paced` false: the sim stage's
    /// first frame, the initial state, written without a substep) is left
    /// out of the rate the ETA extrapolates, with the time it took.
    void update(int done, const std::string& detail, bool paced = true);
    /// An item that needs no work (its output up to date): it leaves the
    /// total, so that the count and the ETA are those of the work still to
    /// do (a resumed stage otherwise ends at "27/49 ... ETA 0:11").
    void skip() { total_ = total_ > 0 ? total_ - 1 : 0; }
    /// Progress inside an item: `done` items finished and `fraction` (0-1)
    /// of the next one, for items that take minutes (a frame of millions of
    /// particles). Throttled: a terminal redraws at most twice a second, a
    /// log (farm jobs) gets a line every 30 s (SPHFX_PROGRESS_SECONDS sets
    /// it), so a long frame still shows it is alive. The ETA counts the fraction.
    /// `detail` is called only when a line is due (this runs every substep).
    void within(int done, double fraction, const std::function<std::string()>& detail);
    void finish();

private:
    void draw(double done, const std::string& detail);
    std::string stage_;
    int total_;
    bool tty_, quiet_;
    std::chrono::steady_clock::time_point start_, lastWithin_;
    double withinInterval_ = 30;  ///< [s] between lines within an item
    int unpacedItems_ = 0;        ///< items left out of the rate
    double unpacedSeconds_ = 0;   ///< [s] they took
    double lastItemEnd_ = 0;      ///< [s] since start_ when the last item was reported
};

/// Seconds left: the items still to do at the rate of the paced ones
/// (elapsed and done less the unpaced items and their time); negative
/// (unknown) before any paced work is done.
double etaSeconds(double elapsed, double done, int total, int unpacedItems, double unpacedSeconds);

/// "1:23" / "1:02:03".
std::string formatDuration(double seconds);

} // namespace sphfx
