/// @file shot_keys.h
/// @brief The one table of shot keys: path, type, range, default, which
/// outputs each decides and what it means. The shot reader consults it for
/// every key it reads (yaml_reader.h), the stage hashes are built from the
/// values it records, `sphfx check` prints them and `sphfx keys --markdown`
/// prints the README's table (a test keeps the two equal).
#pragma once

#include "key_table.h"

#include <string>

namespace sphfx {

const KeyTable& shotKeyTable();

/// The table as a Markdown table (README, `sphfx keys --markdown`).
std::string keyTableMarkdown(const KeyTable& table);

} // namespace sphfx
