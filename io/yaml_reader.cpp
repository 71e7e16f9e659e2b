#include "yaml_reader.h"

#include "errors.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace sphfx {

namespace fs = std::filesystem;

YamlReader::YamlReader(std::string file, const KeyTable& table, std::map<std::string, std::string> overrides)
    : file_(std::move(file)), table_(table), overrides_(std::move(overrides)) {}

void YamlReader::fail(const YAML::Node& n, const std::string& path, const std::string& what) const {
    throw ShotError(fmt::format("{}: {}: {}", where(n, path), path, what));
}

std::string YamlReader::where(const YAML::Node& n, const std::string& path) const {
    for (const auto& [p, text] : overrides_)
        if (path == p || path.rfind(p + ".", 0) == 0 || path.rfind(p + "[", 0) == 0)
            return fmt::format("{} (--set {})", file_, text);
    const YAML::Mark m = n.Mark();
    if (m.is_null()) return file_;
    return fmt::format("{}:{}:{}", file_, m.line + 1, m.column + 1);  // yaml-cpp counts from 0
}

std::string YamlReader::show(const YAML::Node& n) {
    if (!n.IsDefined() || n.IsNull()) return "nothing";
    if (n.IsScalar()) return "'" + n.Scalar() + "'";
    if (n.IsSequence()) return fmt::format("a list of {}", n.size());
    return "a map";
}

std::string YamlReader::join(const std::string& path, const std::string& key) {
    return path.empty() ? key : path + "." + key;
}

void YamlReader::walk(const YAML::Node& map, const std::string& path, bool usedCheck) const {
    for (auto it = map.begin(); it != map.end(); ++it) {
        if (!it->first.IsScalar()) fail(it->first, path, "a key must be a name (got a list or map as a key)");
        const std::string p = join(path, it->first.Scalar());
        const KeySpec* spec = table_.find(KeyTable::patternOf(p));
        if (!spec) {
            std::string list;
            for (const auto& c : table_.childrenOf(KeyTable::patternOf(path))) list += (list.empty() ? "" : ", ") + c;
            fail(it->first, p, fmt::format("unknown key (expected one of: {})", list));
        }
        if (usedCheck && !used_.count(p)) {
            const auto ctx = context_.find(path);
            fail(it->first, p, ctx != context_.end() ? "not used by " + ctx->second
                                                      : std::string("not used here"));
        }
        const YAML::Node child = it->second;
        if (spec->kind == KeyKind::Block && child.IsMap()) walk(child, p, usedCheck);
        if (spec->kind == KeyKind::List && child.IsSequence())
            for (std::size_t i = 0; i < child.size(); ++i)
                if (child[i].IsMap()) walk(child[i], fmt::format("{}[{}]", p, i), usedCheck);
    }
}

void YamlReader::checkKnownKeys(const YAML::Node& root) const {
    if (!root.IsMap()) fail(root, "", fmt::format("wrong type (got {}, expected a map of keys)", show(root)));
    walk(root, "", false);
}

void YamlReader::checkAllUsed(const YAML::Node& root) const { walk(root, "", true); }

const KeySpec& YamlReader::ask(const std::string& path) {
    const KeySpec* spec = table_.find(KeyTable::patternOf(path));
    if (!spec) throw std::logic_error("key read but not in the key table: " + KeyTable::patternOf(path));
    seen_.insert(path);
    return *spec;
}

YAML::Node YamlReader::take(const YAML::Node& map, const std::string& path, const char* key, KeyKind kind,
                            bool isRequired) {
    const std::string p = join(path, key);
    const KeySpec& spec = ask(p);
    if (spec.kind != kind) throw std::logic_error("key read as another kind than its table entry: " + spec.path);
    if (!map.IsMap()) return YAML::Node(YAML::NodeType::Undefined);
    YAML::Node n = map[key];
    if (!n.IsDefined() || n.IsNull()) {
        if (isRequired) fail(map, p, "missing required key");
        return YAML::Node(YAML::NodeType::Undefined);
    }
    used_.insert(p);
    return n;
}

void YamlReader::put(const std::string& path, const std::string& value, bool given) {
    const auto it = valueIndex_.find(path);
    if (it != valueIndex_.end()) {
        values_[it->second].value = value;
        values_[it->second].given = given;
        return;
    }
    valueIndex_[path] = values_.size();
    values_.push_back({path, table_.find(KeyTable::patternOf(path)), value, given});
}

void YamlReader::record(const std::string& path, const std::string& value) {
    const auto it = valueIndex_.find(path);
    if (it == valueIndex_.end()) throw std::logic_error("record: key not read yet: " + path);
    values_[it->second].value = value;
}

bool YamlReader::has(const YAML::Node& map, const std::string& path, const char* key) {
    ask(join(path, key));
    if (!map.IsMap()) return false;
    const YAML::Node n = map[key];
    return n.IsDefined() && !n.IsNull();
}

YAML::Node YamlReader::block(const YAML::Node& map, const std::string& path, const char* key, bool isRequired) {
    YAML::Node n = take(map, path, key, KeyKind::Block, isRequired);
    if (n.IsDefined() && !n.IsMap())
        fail(n, join(path, key), fmt::format("wrong type (got {}, expected a map)", show(n)));
    return n;
}

YAML::Node YamlReader::list(const YAML::Node& map, const std::string& path, const char* key, bool isRequired) {
    YAML::Node n = take(map, path, key, KeyKind::List, isRequired);
    if (n.IsDefined() && !n.IsSequence())
        fail(n, join(path, key), fmt::format("wrong type (got {}, expected a list)", show(n)));
    return n;
}

YAML::Node YamlReader::value(const YAML::Node& map, const std::string& path, const char* key, bool isRequired) {
    YAML::Node n = take(map, path, key, KeyKind::Value, isRequired);
    if (n.IsDefined()) put(join(path, key), flowText(n), true);
    return n;
}

double YamlReader::numberNode(const YAML::Node& n, const std::string& path) const {
    if (!n.IsScalar()) fail(n, path, fmt::format("wrong type (got {}, expected a number)", show(n)));
    double v;
    try {
        v = n.as<double>();
    } catch (const YAML::Exception&) {
        fail(n, path, fmt::format("wrong type (got {}, expected a number)", show(n)));
    }
    if (!std::isfinite(v)) fail(n, path, fmt::format("not a finite number (got {})", show(n)));
    return v;
}

double YamlReader::number(const YAML::Node& map, const std::string& path, const char* key, double dflt, double lo,
                          double hi, bool loOpen, bool isRequired) {
    const std::string p = join(path, key);
    const YAML::Node n = take(map, path, key, KeyKind::Value, isRequired);
    if (!n.IsDefined()) {
        put(p, fmt::format("{}", dflt), false);
        return dflt;
    }
    const double v = numberNode(n, p);
    const bool below = loOpen ? !(v > lo) : !(v >= lo);
    if (below || v > hi) {
        std::string range = hi == HUGE_VAL ? fmt::format("{} {}", loOpen ? ">" : ">=", lo)
                                           : fmt::format("in {}{}, {}]", loOpen ? "(" : "[", lo, hi);
        fail(n, p, fmt::format("out of range (got {}, expected {})", n.Scalar(), range));
    }
    put(p, fmt::format("{}", v), true);
    return v;
}

int YamlReader::integer(const YAML::Node& map, const std::string& path, const char* key, int dflt, int lo, int hi) {
    const std::string p = join(path, key);
    const YAML::Node n = take(map, path, key, KeyKind::Value, false);
    if (!n.IsDefined()) {
        put(p, fmt::format("{}", dflt), false);
        return dflt;
    }
    long v;
    try {
        if (!n.IsScalar()) throw YAML::Exception(YAML::Mark::null_mark(), "");
        v = n.as<long>();
    } catch (const YAML::Exception&) {
        fail(n, p, fmt::format("wrong type (got {}, expected an integer)", show(n)));
    }
    if (v < lo || v > hi) fail(n, p, fmt::format("out of range (got {}, expected in [{}, {}])", v, lo, hi));
    put(p, fmt::format("{}", v), true);
    return int(v);
}

bool YamlReader::boolean(const YAML::Node& map, const std::string& path, const char* key, bool dflt) {
    const std::string p = join(path, key);
    const YAML::Node n = take(map, path, key, KeyKind::Value, false);
    bool v = dflt;
    if (n.IsDefined()) {
        try {
            if (!n.IsScalar()) throw YAML::Exception(YAML::Mark::null_mark(), "");
            v = n.as<bool>();
        } catch (const YAML::Exception&) {
            fail(n, p, fmt::format("wrong type (got {}, expected true or false)", show(n)));
        }
    }
    put(p, v ? "true" : "false", n.IsDefined());
    return v;
}

std::string YamlReader::string(const YAML::Node& map, const std::string& path, const char* key,
                               const std::string& dflt, bool isRequired) {
    const std::string p = join(path, key);
    const YAML::Node n = take(map, path, key, KeyKind::Value, isRequired);
    if (!n.IsDefined()) {
        put(p, dflt, false);
        return dflt;
    }
    if (!n.IsScalar()) fail(n, p, fmt::format("wrong type (got {}, expected a string)", show(n)));
    put(p, n.Scalar(), true);
    return n.Scalar();
}

std::string YamlReader::choice(const YAML::Node& map, const std::string& path, const char* key,
                               const std::string& dflt, std::initializer_list<const char*> choices, const char* what,
                               bool isRequired) {
    return choice(map, path, key, dflt, std::vector<std::string>(choices.begin(), choices.end()), what, isRequired);
}

std::string YamlReader::choice(const YAML::Node& map, const std::string& path, const char* key,
                               const std::string& dflt, const std::vector<std::string>& choices, const char* what,
                               bool isRequired) {
    const std::string v = string(map, path, key, dflt, isRequired);
    std::string list;
    for (const auto& c : choices) {
        if (v == c) return v;
        list += (list.empty() ? "" : ", ") + c;
    }
    fail(map[key], join(path, key), fmt::format("unknown {} (got '{}', expected {})", what, v, list));
}

void YamlReader::vec3Node(const YAML::Node& n, const std::string& path, float out[3]) const {
    if (!n.IsSequence() || n.size() != 3)
        fail(n, path, fmt::format("wrong type (got {}, expected a list of 3 numbers [x, y, z])", show(n)));
    for (int a = 0; a < 3; ++a) out[a] = float(numberNode(n[a], fmt::format("{}[{}]", path, a)));
}

std::array<float, 3> YamlReader::vec3(const YAML::Node& map, const std::string& path, const char* key,
                                      std::array<float, 3> dflt, bool isRequired) {
    const std::string p = join(path, key);
    const YAML::Node n = take(map, path, key, KeyKind::Value, isRequired);
    std::array<float, 3> v = dflt;
    if (n.IsDefined()) vec3Node(n, p, v.data());
    put(p, fmt::format("[{}, {}, {}]", v[0], v[1], v[2]), n.IsDefined());
    return v;
}

std::array<float, 3> YamlReader::direction(const YAML::Node& map, const std::string& path, const char* key,
                                           std::array<float, 3> dflt, const char* what) {
    std::array<float, 3> v = vec3(map, path, key, dflt);
    const float l = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (!(l > 0)) fail(map[key], join(path, key), fmt::format("zero vector (expected {})", what));
    for (float& c : v) c /= l;
    return v;
}

std::string flowText(const YAML::Node& n) {
    if (n.IsScalar()) return n.Scalar();
    YAML::Emitter e;
    e << YAML::Flow << n;
    return e.c_str();
}

namespace {
/// YAML allows a key once per map; yaml-cpp keeps both entries and a look-up
/// finds the first, so `fps: 30` added under an earlier `fps: 24` was
/// silently ignored. Refused, naming both lines.
void refuseDuplicateKeys(const YAML::Node& n, const std::string& path, const std::string& name) {
    if (n.IsMap()) {
        std::map<std::string, YAML::Mark> seen;
        for (auto it = n.begin(); it != n.end(); ++it) {
            if (!it->first.IsScalar()) continue;  // the key table's walk names it
            const std::string p = YamlReader::join(path, it->first.Scalar());
            const auto [first, fresh] = seen.emplace(it->first.Scalar(), it->first.Mark());
            if (!fresh) {
                const YAML::Mark m = it->first.Mark();
                throw ShotError(fmt::format("{}:{}:{}: {}: duplicate key (first given at line {}; a key may appear "
                                            "once in a map)",
                                            name, m.line + 1, m.column + 1, p, first->second.line + 1));
            }
            refuseDuplicateKeys(it->second, p, name);
        }
    } else if (n.IsSequence()) {
        for (std::size_t i = 0; i < n.size(); ++i) refuseDuplicateKeys(n[i], fmt::format("{}[{}]", path, i), name);
    }
}
} // namespace

YAML::Node parseYamlText(const std::string& text, const std::string& name) {
    YAML::Node root;
    try {
        root = YAML::Load(text);
    } catch (const YAML::ParserException& e) {
        throw ShotError(fmt::format("{}:{}:{}: YAML syntax error: {}", name, e.mark.line + 1, e.mark.column + 1, e.msg));
    }
    refuseDuplicateKeys(root, "", name);
    return root;
}

YAML::Node readYamlFile(const fs::path& file, const char* what) {
    std::ifstream in(file, std::ios::binary);
    if (!in) throw ShotError(fmt::format("{}: cannot open {} file ({})", file.string(), what, std::strerror(errno)));
    std::stringstream ss;
    ss << in.rdbuf();
    return parseYamlText(ss.str(), file.string());
}

std::string applyOverride(YAML::Node root, const std::string& text, const std::string& file) {
    const auto eq = text.find('=');
    if (eq == std::string::npos || eq == 0)
        throw ShotError(fmt::format("{} (--set {}): expected key.path=value", file, text));
    const std::string key = text.substr(0, eq), value = text.substr(eq + 1);
    // Components split at dots; a list item also as the messages and `check`
    // print it, `fluids[0].emitters[1].rate` (= fluids.0.emitters.1.rate),
    // or by name, `fluids[water]`.
    std::vector<std::string> parts;
    std::stringstream ss(key);
    for (std::string p; std::getline(ss, p, '.');) {
        const auto bad = [&](const char* what) {
            return ShotError(fmt::format("{} (--set {}): {} in key path", file, text, what));
        };
        if (p.empty()) throw bad("empty component");
        const auto open = p.find('[');
        if (open == 0) throw bad("'[' without a key before it");
        if (p.find(']') != std::string::npos && open == std::string::npos) throw bad("']' without '['");
        parts.push_back(p.substr(0, open));
        for (std::size_t at = open; at != std::string::npos;) {
            const auto close = p.find(']', at);
            if (close == std::string::npos) throw bad("'[' without ']'");
            if (close == at + 1) throw bad("empty '[]'");
            parts.push_back(p.substr(at + 1, close - at - 1));
            if (close + 1 == p.size()) break;
            if (p[close + 1] != '[') throw bad("text after ']' (a dot must follow it)");
            at = close + 1;
        }
    }
    YAML::Node parsed;
    try {
        parsed = YAML::Load(value);
    } catch (const YAML::ParserException& e) {
        throw ShotError(fmt::format("{} (--set {}): YAML syntax error in the value: {}", file, text, e.msg));
    }
    YAML::Node cur = root;
    std::string canon;
    for (std::size_t i = 0; i < parts.size(); ++i) {
        const std::string& p = parts[i];
        const bool last = i + 1 == parts.size();
        if (cur.IsSequence()) {
            std::size_t idx = cur.size();
            char* end = nullptr;
            const unsigned long v = std::strtoul(p.c_str(), &end, 10);
            if (end && *end == '\0') idx = v;
            else
                for (std::size_t k = 0; k < cur.size(); ++k)
                    if (cur[k].IsMap() && cur[k]["name"] && cur[k]["name"].IsScalar() && cur[k]["name"].Scalar() == p)
                        idx = k;
            if (idx >= cur.size()) {
                // Name the items a name or an index would reach.
                std::vector<std::string> names;
                for (std::size_t k = 0; k < cur.size(); ++k)
                    if (cur[k].IsMap() && cur[k]["name"] && cur[k]["name"].IsScalar())
                        names.push_back(fmt::format("'{}'", cur[k]["name"].Scalar()));
                const std::string known =
                    names.empty() ? "" : fmt::format(", named {}", fmt::join(names, ", "));
                throw ShotError(fmt::format("{} (--set {}): {}: no list item '{}' (the list has {} item(s){}: "
                                            "give a name or an index from 0)",
                                            file, text, canon, p, cur.size(), known));
            }
            canon += fmt::format("[{}]", idx);
            if (last) {
                cur[idx] = parsed;
                break;
            }
            cur.reset(cur[idx]);
        } else {
            if (!cur.IsMap() && cur.IsDefined() && !cur.IsNull())
                throw ShotError(fmt::format("{} (--set {}): {} is not a map", file, text, canon));
            canon += (canon.empty() ? "" : ".") + p;
            if (last) {
                cur[p] = parsed;
                break;
            }
            YAML::Node next = cur[p];
            if (!next.IsDefined() || next.IsNull()) {
                cur[p] = YAML::Node(YAML::NodeType::Map);
                next = cur[p];
            }
            cur.reset(next);
        }
    }
    return canon;
}

} // namespace sphfx
