/// @file sources.h
/// @brief Initial fluid: fill shapes with particles on a cubic lattice.
#pragma once

#include "particles.h"

#include <cstdint>
#include <vector>

namespace sphfx {

/// Number of lattice points along one axis of length `extent` at `spacing`.
/// A box whose edge is an integer multiple of the spacing (within 1e-4) holds
/// exactly that many layers, each half a spacing from the faces.
int latticeCount(double extent, double spacing);

/// Append particles on a lattice filling `box`, centred in it, at rest.
/// Ids continue from `nextId`. Returns the number added.
std::size_t fillBox(const Box3& box, float spacing, uint8_t fluid, bool multiFluid, ParticleFrame& out,
                    uint32_t& nextId);

struct SimParams;

/// A source that overlapped fluid placed before it (buildInitialParticles).
struct SourceOverlap {
    std::size_t fluid = 0;
    int index = 0;     ///< among the fluid's boxes, or among its fills
    bool box = true;   ///< a box source; else a fill (sphere or mesh)
    std::size_t dropped = 0, filled = 0;  ///< left out, of the particles it filled
};

/// The particles a shot starts with: every fluid's sources (boxes, then
/// filled shapes), in fluid order, ids 0..N-1 in that order (the `fluid`
/// array only when there are several). Sources form a union: a particle
/// within half a spacing of one an earlier source placed (any fluid) is
/// left out, and reported in `overlaps`.
ParticleFrame buildInitialParticles(const SimParams& params, uint32_t& nextId,
                                    std::vector<SourceOverlap>* overlaps = nullptr);

} // namespace sphfx
