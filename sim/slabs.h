/// @file slabs.h
/// @brief The domain split over ranks (sph_core.h, "Several processes"):
/// slabs of whole neighbour-grid cells along one axis, balanced by particle
/// count, and particle rows packed into byte buffers for the message layer.
#pragma once

#include "comm.h"
#include "particles.h"

#include <cstdint>
#include <string>
#include <vector>

namespace sphfx {

/// Rank r owns the cell layers [bounds[r], bounds[r + 1]) along `axis`.
struct SlabPartition {
    int axis = 0;
    std::vector<int> bounds;  ///< ranks + 1 entries, bounds[0] = 0, last = layers
    int ranks() const { return int(bounds.size()) - 1; }
    int owner(int layer) const;
};

/// Fewest cell layers a slab may have: the first and last slabs then hold
/// every particle whose wall images cross their end faces, so no rank
/// needs another's images.
inline constexpr int kMinSlabLayers = 3;

/// Slab bounds for `ranks` ranks from a per-layer particle count: each slab
/// takes the layers until its share of the particles is reached, at least
/// kMinSlabLayers each. Throws std::invalid_argument (naming `what`) when
/// the layers are too few for the ranks.
SlabPartition partitionSlabs(int axis, const std::vector<int64_t>& perLayer, int ranks, const std::string& what);

/// Largest rank's particles over the mean (1 = balanced).
double slabImbalance(const std::vector<int64_t>& perRank);

/// Rows `idx` of every array in use (positions, velocities, density,
/// pressure, id, fluid, death, solver state), in that order.
Bytes packRows(const ParticleFrame& p, const std::vector<uint32_t>& idx);
/// Append rows packed by packRows from a frame with the same arrays in use.
/// Returns how many.
std::size_t unpackRows(ParticleFrame& p, const Bytes& b);
/// Only the named arrays' rows `idx` (a halo update), and their counterpart.
Bytes packValues(const std::vector<const std::vector<float>*>& arrays, const std::vector<uint32_t>& idx);
void unpackValues(const std::vector<std::vector<float>*>& arrays, const std::vector<uint32_t>& idx, const Bytes& b);

} // namespace sphfx
