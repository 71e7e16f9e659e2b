#include "key_table.h"

#include <stdexcept>

namespace sphfx {

const char* affectsName(Affects a) {
    switch (a) {
    case Affects::Simulation: return "simulation";
    case Affects::Surface: return "surface";
    case Affects::OutputNames: return "output names";
    case Affects::Nothing: return "nothing";
    }
    return "?";
}

KeyTable::KeyTable(std::vector<KeySpec> keys) : keys_(std::move(keys)) {
    for (std::size_t i = 0; i < keys_.size(); ++i)
        if (!index_.emplace(keys_[i].path, i).second)
            throw std::logic_error("key table: '" + keys_[i].path + "' listed twice");
    for (const auto& k : keys_) {
        const auto dot = k.path.rfind('.');
        if (dot == std::string::npos) continue;
        std::string parent = k.path.substr(0, dot);
        if (parent.size() > 2 && parent.compare(parent.size() - 2, 2, "[]") == 0) parent.resize(parent.size() - 2);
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
    std::vector<std::string> out;
    for (const auto& k : keys_) {
        const auto dot = k.path.rfind('.');
        std::string parent = dot == std::string::npos ? "" : k.path.substr(0, dot);
        if (parent.size() > 2 && parent.compare(parent.size() - 2, 2, "[]") == 0) parent.resize(parent.size() - 2);
        std::string pp = parentPattern;
        if (pp.size() > 2 && pp.compare(pp.size() - 2, 2, "[]") == 0) pp.resize(pp.size() - 2);
        if (parent == pp) out.push_back(dot == std::string::npos ? k.path : k.path.substr(dot + 1));
    }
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
