/// @file interrupt.h
/// @brief SIGINT/SIGTERM (Ctrl-C, farm pre-emption) stop a run at the next
/// frame boundary: the frame in flight is finished and written, and the
/// command exits with code 4. A SIGKILL is covered by checkpoints instead.
#pragma once

#include <stdexcept>

namespace sphfx {

class Interrupted : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

void installInterruptHandlers();
bool interruptRequested();
/// The signal that arrived (0: none).
int interruptSignal();
/// Throw Interrupted if a signal arrived (call between frames).
void throwIfInterrupted(int nextFrame);
[[noreturn]] void throwInterrupted(int signal, int nextFrame);

} // namespace sphfx
