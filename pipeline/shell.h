/// @file shell.h
/// @brief Running the external programs the pipeline drives (sbatch, ffmpeg):
/// a bash-safe quote, and a command whose failure is an IoError with its output.
#pragma once

#include <string>

namespace sphfx {

/// `s` single-quoted for bash (embedded quotes escaped).
std::string shellQuote(const std::string& s);
/// Run `cmd` through the shell with stderr joined to stdout; its output with
/// trailing newlines removed. IoError naming the command and its output when
/// it cannot start or exits non-zero.
std::string runCommand(const std::string& cmd);

} // namespace sphfx
