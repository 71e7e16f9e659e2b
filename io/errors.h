/// @file errors.h
/// @brief Typed errors for bad input. Only main() catches them and turns them
/// into exit codes (2 = bad input).
#pragma once

#include <stdexcept>
#include <string>

namespace sphfx {

/// Bad shot file or command-line override. what() is the full message,
/// "shot.yaml:LINE:COL: key.path: what is wrong (got X, expected Y)".
class ShotError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// An input or output file could not be read or written.
class IoError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

} // namespace sphfx
