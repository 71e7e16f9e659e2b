#include "key_table.h"

#include <stdexcept>

namespace sphfx {

const char* affectsName(Affects a) {
    switch (a) {
    case Affects::Simulation: return "simulation";
    case Affects::Surface: return "surface";
    case Affects::Preview: return "preview";
    case Affects::OutputNames: return "output names";
    case Affects::Nothing: return "nothing";
    }
    return "?";
}

namespace {
/// The block or list pattern a key pattern sits in ("" at the top level):
/// "fluids[].emitters[].rate" -> "fluids[].emitters", "fluids[]" -> "fluids".
std::string parentOf(const std::string& pattern) {
    const auto dot = pattern.rfind('.');
    if (dot == std::string::npos) return "";
    std::string p = pattern.substr(0, dot);
    if (p.size() > 2 && p.compare(p.size() - 2, 2, "[]") == 0) p.resize(p.size() - 2);
    return p;
}
std::string nameOf(const std::string& pattern) {
    const auto dot = pattern.rfind('.');
    return dot == std::string::npos ? pattern : pattern.substr(dot + 1);
}
} // namespace

KeyTable::KeyTable(std::vector<KeySpec> keys) : keys_(std::move(keys)) {
    for (std::size_t i = 0; i < keys_.size(); ++i)
        if (!index_.emplace(keys_[i].path, i).second)
            throw std::logic_error("key table: '" + keys_[i].path + "' listed twice");
    for (const auto& k : keys_) {
        const std::string parent = parentOf(k.path);
        if (parent.empty()) continue;
        const KeySpec* p = find(parent);
        if (!p || p->kind == KeyKind::Value)
            throw std::logic_error("key table: '" + k.path + "' has no block or list '" + parent + "' above it");
    }
}

const KeySpec* KeyTable::find(const std::string& pattern) const {
    const auto it = index_.find(pattern);
    return it == index_.end() ? nullptr : &keys_[it->second];
}

std::vector<std::string> KeyTable::childrenOf(const std::string& parentPattern) const {
    // a list item's keys sit under the list: "fluids[]" -> "fluids"
    std::string at = parentPattern;
    if (at.size() > 2 && at.compare(at.size() - 2, 2, "[]") == 0) at.resize(at.size() - 2);
    std::vector<std::string> out;
    for (const auto& k : keys_)
        if (parentOf(k.path) == at) out.push_back(nameOf(k.path));
    return out;
}

std::string KeyTable::patternOf(const std::string& concretePath) {
    std::string out;
    out.reserve(concretePath.size());
    for (std::size_t i = 0; i < concretePath.size(); ++i) {
        out += concretePath[i];
        if (concretePath[i] != '[') continue;
        while (i + 1 < concretePath.size() && concretePath[i + 1] >= '0' && concretePath[i + 1] <= '9') ++i;
    }
    return out;
}

} // namespace sphfx
