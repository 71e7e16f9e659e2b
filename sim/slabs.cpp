#include "slabs.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace sphfx {

int SlabPartition::owner(int layer) const {
    // the last r with bounds[r] <= layer
    const auto it = std::upper_bound(bounds.begin() + 1, bounds.end() - 1, layer);
    return int(it - (bounds.begin() + 1));
}

SlabPartition partitionSlabs(int axis, const std::vector<int64_t>& perLayer, int ranks, const std::string& what) {
    const int layers = int(perLayer.size());
    if (ranks < 1) throw std::invalid_argument("partitionSlabs: no ranks");
    if (layers < kMinSlabLayers * ranks)
        throw std::invalid_argument(fmt::format(
            "{}: the domain is {} cells of the kernel radius along {}, too few for {} ranks ({} cells each at "
            "least); run on fewer ranks",
            what, layers, "xyz"[axis], ranks, kMinSlabLayers));
    int64_t total = 0;
    for (int64_t c : perLayer) total += c;
    SlabPartition s;
    s.axis = axis;
    s.bounds.assign(std::size_t(ranks) + 1, 0);
    s.bounds[std::size_t(ranks)] = layers;
    int64_t below = 0;
    int l = 0;
    for (int r = 1; r < ranks; ++r) {
        const int lo = s.bounds[std::size_t(r) - 1] + kMinSlabLayers;
        const int hi = layers - kMinSlabLayers * (ranks - r);
        // integer arithmetic: the same bounds on every rank and machine
        const int64_t target = (total * r) / ranks;
        while (l < lo) below += perLayer[std::size_t(l++)];
        while (l < hi && below + perLayer[std::size_t(l)] <= target) below += perLayer[std::size_t(l++)];
        s.bounds[std::size_t(r)] = l;
    }
    return s;
}

double slabImbalance(const std::vector<int64_t>& perRank) {
    int64_t total = 0, most = 0;
    for (int64_t c : perRank) total += c, most = std::max(most, c);
    return total > 0 ? double(most) * double(perRank.size()) / double(total) : 1.0;
}

namespace {
template <class T>
void put(Bytes& b, const std::vector<T>& a, const std::vector<uint32_t>& idx) {
    const std::size_t o = b.size();
    b.resize(o + idx.size() * sizeof(T));
    T* d = reinterpret_cast<T*>(b.data() + o);  // NOLINT: byte buffer of trivially copyable values
    for (std::size_t k = 0; k < idx.size(); ++k) std::memcpy(d + k, &a[idx[k]], sizeof(T));
}
template <class T>
void take(std::vector<T>& a, std::size_t base, std::size_t n, const Bytes& b, std::size_t& o) {
    if (o + n * sizeof(T) > b.size()) throw std::runtime_error("unpackRows: truncated buffer");
    std::memcpy(a.data() + base, b.data() + o, n * sizeof(T));
    o += n * sizeof(T);
}
} // namespace

namespace {
/// Header: row count, which optional arrays are in use, solver state arrays.
struct RowsHeader {
    uint64_t n;
    uint32_t optional;  ///< 1 pressure, 2 fluid, 4 death
    uint32_t state;
};
} // namespace

Bytes packRows(const ParticleFrame& p, const std::vector<uint32_t>& idx) {
    Bytes b;
    const RowsHeader h{idx.size(),
                       uint32_t((p.pressure.empty() ? 0 : 1) | (p.fluid.empty() ? 0 : 2) | (p.death.empty() ? 0 : 4)),
                       uint32_t(p.state.size())};
    b.resize(sizeof h);
    std::memcpy(b.data(), &h, sizeof h);
    for (const auto* a : {&p.px, &p.py, &p.pz, &p.vx, &p.vy, &p.vz, &p.density}) put(b, *a, idx);
    if (!p.pressure.empty()) put(b, p.pressure, idx);
    put(b, p.id, idx);
    if (!p.fluid.empty()) put(b, p.fluid, idx);
    if (!p.death.empty()) put(b, p.death, idx);
    for (const auto& a : p.state) put(b, a, idx);
    return b;
}

std::size_t unpackRows(ParticleFrame& p, const Bytes& b) {
    if (b.empty()) return 0;
    RowsHeader h{};
    if (b.size() < sizeof h) throw std::runtime_error("unpackRows: truncated buffer");
    std::memcpy(&h, b.data(), sizeof h);
    const std::size_t n = h.n;
    if (n == 0) return 0;
    std::size_t o = sizeof h;
    const std::size_t base = p.size();
    // A frame that has no particles takes the sender's arrays; one that has
    // must use the same.
    const bool pr = h.optional & 1, fl = h.optional & 2, de = h.optional & 4;
    if (base > 0 && (pr != !p.pressure.empty() || fl != !p.fluid.empty() || de != !p.death.empty() ||
                     h.state != p.state.size()))
        throw std::logic_error("unpackRows: the buffer holds other arrays than this frame");
    p.resize(base + n);
    if (pr) p.pressure.resize(base + n);
    if (fl) p.fluid.resize(base + n);
    if (de) p.death.resize(base + n);
    p.state.resize(h.state);
    for (auto& a : p.state) a.resize(base + n);
    for (auto* a : {&p.px, &p.py, &p.pz, &p.vx, &p.vy, &p.vz, &p.density}) take(*a, base, n, b, o);
    if (pr) take(p.pressure, base, n, b, o);
    take(p.id, base, n, b, o);
    if (fl) take(p.fluid, base, n, b, o);
    if (de) take(p.death, base, n, b, o);
    for (auto& a : p.state) take(a, base, n, b, o);
    if (o != b.size()) throw std::runtime_error("unpackRows: the buffer's size does not match its header");
    return n;
}

Bytes packValues(const std::vector<const std::vector<float>*>& arrays, const std::vector<uint32_t>& idx) {
    Bytes b;
    for (const auto* a : arrays) put(b, *a, idx);
    return b;
}

void unpackValues(const std::vector<std::vector<float>*>& arrays, const std::vector<uint32_t>& idx, const Bytes& b) {
    if (b.size() != arrays.size() * idx.size() * sizeof(float))
        throw std::logic_error(fmt::format("halo update: {} bytes for {} particles of {} arrays; the ranks' halos "
                                           "disagree",
                                           b.size(), idx.size(), arrays.size()));
    std::size_t o = 0;
    for (auto* a : arrays)
        for (uint32_t i : idx) {
            std::memcpy(&(*a)[i], b.data() + o, sizeof(float));
            o += sizeof(float);
        }
}

} // namespace sphfx
