#include "interrupt.h"

#include <atomic>
#include <csignal>
#include <fmt/format.h>

namespace sphfx {

namespace {
std::atomic<int> gSignal{0};
extern "C" void onSignal(int sig) { gSignal.store(sig); }
} // namespace

void installInterruptHandlers() {
    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
}

bool interruptRequested() { return gSignal.load() != 0; }

int interruptSignal() { return gSignal.load(); }

void throwInterrupted(int signal, int nextFrame) {
    throw Interrupted(fmt::format("interrupted by signal {} before frame {}; every earlier frame is complete, "
                                  "run the same command again to resume",
                                  signal, nextFrame));
}

void throwIfInterrupted(int nextFrame) {
    if (const int s = gSignal.load()) throwInterrupted(s, nextFrame);
}

} // namespace sphfx
