/// @file frame_range.h
/// @brief Farm-style frame lists: "1-100", "1-100x2" (step), "5,7,9-12",
/// and output patterns with frame padding ("$F4", "$F", "####").
#pragma once

#include <string>
#include <vector>

namespace sphfx {

/// Parse a frame list into sorted, unique frame numbers. Throws
/// std::invalid_argument with a message saying what is wrong.
std::vector<int> parseFrameRange(const std::string& text);

/// Compact form of a sorted frame list ("1-10,12,20-30x2"), for messages.
std::string formatFrameList(const std::vector<int>& frames);

/// True if the pattern holds a frame token ($F, $Fn or a run of '#').
bool hasFrameToken(const std::string& pattern);

/// Replace frame tokens: "$F4" -> zero-padded to 4, "$F" -> unpadded,
/// "####" -> padded to the run length (Houdini / Nuke conventions).
std::string expandFramePattern(const std::string& pattern, int frame);

} // namespace sphfx
