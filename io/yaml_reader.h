/// @file yaml_reader.h
/// @brief A YAML reader driven by a table of keys, shared by shot and study
/// files.
///
/// In: a YAML tree, the file name (for messages), a KeyTable and the paths
/// that `--set` overrides wrote. Out: typed values, every error a ShotError
/// "file:line:col: key.path: what is wrong (got X, expected Y)".
///
/// The table is the only list of keys (pbrt-v4's paramdict idea: a parameter
/// nobody read is an error):
///  - before parsing, `checkKnownKeys` refuses every key whose path is not in
///    the table, listing the keys the table has at that place;
///  - every accessor asks the table for the key it reads (a key read but not
///    in the table is a programming error: std::logic_error), marks it used
///    and records its resolved value (default included) for the hashes;
///  - after parsing, `checkAllUsed` refuses every key that is in the table
///    but was not read here ("not used by shape 'box'").
#pragma once

#include "key_table.h"

#include <yaml-cpp/yaml.h>

#include <array>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

namespace sphfx {

class YamlReader {
public:
    /// `overrides`: canonical key path -> the --set text that wrote it.
    YamlReader(std::string file, const KeyTable& table, std::map<std::string, std::string> overrides = {});

    [[noreturn]] void fail(const YAML::Node& n, const std::string& path, const std::string& what) const;
    /// "file:line:col" of a node, or "file (--set k=v)" if an override wrote it.
    std::string where(const YAML::Node& n, const std::string& path) const;
    static std::string show(const YAML::Node& n);
    static std::string join(const std::string& path, const std::string& key);

    /// Refuse keys the table does not have (call before reading).
    void checkKnownKeys(const YAML::Node& root) const;
    /// Refuse keys that are in the table but were not read (call after).
    void checkAllUsed(const YAML::Node& root) const;
    /// Names the choice that decides a block's keys, for "not used by ...".
    void setContext(const std::string& blockPath, const std::string& text) { context_[blockPath] = text; }

    // Accessors: map[key] at `path`; each consults the table and records.
    bool has(const YAML::Node& map, const std::string& path, const char* key);
    /// A block (map) or list key; an undefined node when absent and optional.
    YAML::Node block(const YAML::Node& map, const std::string& path, const char* key, bool isRequired = false);
    YAML::Node list(const YAML::Node& map, const std::string& path, const char* key, bool isRequired = false);
    /// A value key's raw node (recorded as written); undefined when absent.
    YAML::Node value(const YAML::Node& map, const std::string& path, const char* key, bool isRequired = false);
    /// A number in [lo, hi] (or (lo, hi] with loOpen).
    double number(const YAML::Node& map, const std::string& path, const char* key, double dflt, double lo, double hi,
                  bool loOpen, bool isRequired = false);
    int integer(const YAML::Node& map, const std::string& path, const char* key, int dflt, int lo, int hi);
    bool boolean(const YAML::Node& map, const std::string& path, const char* key, bool dflt);
    std::string string(const YAML::Node& map, const std::string& path, const char* key, const std::string& dflt,
                       bool isRequired = false);
    /// One of `choices`.
    std::string choice(const YAML::Node& map, const std::string& path, const char* key, const std::string& dflt,
                       std::initializer_list<const char*> choices, const char* what, bool isRequired = false);
    std::string choice(const YAML::Node& map, const std::string& path, const char* key, const std::string& dflt,
                       const std::vector<std::string>& choices, const char* what, bool isRequired = false);
    std::array<float, 3> vec3(const YAML::Node& map, const std::string& path, const char* key,
                              std::array<float, 3> dflt, bool isRequired = false);
    /// A unit vector (normalised); zero is an error.
    std::array<float, 3> direction(const YAML::Node& map, const std::string& path, const char* key,
                                   std::array<float, 3> dflt, const char* what);
    /// Replace the recorded value of an already-read key by its resolved form.
    void record(const std::string& path, const std::string& value);

    // Value-level helpers (no key: the caller already holds the node).
    double numberNode(const YAML::Node& n, const std::string& path) const;
    void vec3Node(const YAML::Node& n, const std::string& path, float out[3]) const;

    const std::vector<KeyValue>& values() const { return values_; }
    /// Every concrete key path an accessor asked for, present or not.
    const std::set<std::string>& seen() const { return seen_; }

private:
    /// The table entry of a concrete key path (logic_error if none); noted as asked.
    const KeySpec& ask(const std::string& path);
    YAML::Node take(const YAML::Node& map, const std::string& path, const char* key, KeyKind kind, bool isRequired);
    void put(const std::string& path, const std::string& value, bool given);
    void walk(const YAML::Node& map, const std::string& path, bool usedCheck) const;

    std::string file_;
    const KeyTable& table_;
    std::map<std::string, std::string> overrides_;
    std::set<std::string> used_, seen_;
    std::map<std::string, std::string> context_;
    std::vector<KeyValue> values_;
    std::map<std::string, std::size_t> valueIndex_;
};

/// Parse YAML text; a syntax error, or a key given twice in one map, is a
/// ShotError at its line and column.
YAML::Node parseYamlText(const std::string& text, const std::string& name);
/// Read and parse a file (ShotError if it cannot be opened).
YAML::Node readYamlFile(const std::filesystem::path& file, const char* what);
/// Apply "a.b.c=value" to the tree (list items by index or by `name`);
/// returns the canonical path ("fluids[0].viscosity").
std::string applyOverride(YAML::Node root, const std::string& text, const std::string& file);
/// Canonical one-line text of a node (flow style), for records and messages.
std::string flowText(const YAML::Node& n);

} // namespace sphfx
