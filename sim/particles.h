/// @file particles.h
/// @brief The plain particle data every stage exchanges: a struct-of-arrays
/// frame (positions, velocities, density, pressure, stable ids) plus the time
/// it belongs to. No behaviour beyond sizing; stages own their own scratch.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace sphfx {

/// Resize v to n, growing its storage to n + n/16 when it must grow (not
/// the standard library's doubling) and returning storage held beyond
/// n + n/4: arrays rebuilt every substep whose length drifts (images, cell
/// tables) then hold at most a quarter more than they use.
template <class V>
void resizeWithHeadroom(V& v, std::size_t n) {
    if (v.capacity() < n) v.reserve(n + n / 16);
    v.resize(n);
    if (v.capacity() > n + n / 4 + 64) v.shrink_to_fit();
}

/// Struct-of-arrays particle store. Positions/velocities are single precision
/// (metres, metres per second): float resolves 0.1 micrometre at 10 m, far
/// below any particle spacing a shot uses.
///
/// `id` is a stable global id (never reused, never renumbered when particles
/// are re-sorted or, later, migrated between ranks). `fluid` is allocated only
/// when the scene has more than one fluid; `pressure` only when an output
/// asks for it.
struct ParticleFrame {
    std::vector<float> px, py, pz;   ///< position [m]
    std::vector<float> vx, vy, vz;   ///< velocity [m/s]
    std::vector<float> density;      ///< [kg/m^3]
    std::vector<float> pressure;     ///< [Pa], optional (empty when unused)
    std::vector<uint32_t> id;        ///< stable global id
    std::vector<uint8_t> fluid;      ///< fluid index, optional (empty: all fluid 0)
    std::vector<float> death;        ///< time of death [s], optional (only if an emitter has a lifetime)
    /// Per-particle solver state a resume needs (DFSPH's warm-start
    /// pressures), opaque to every other stage: carried through sorting,
    /// emission, removal and checkpoints, never written to caches. New
    /// particles start at 0.
    std::vector<std::vector<float>> state;

    int frame = 0;          ///< frame number this state belongs to
    double timeSeconds = 0; ///< simulated time [s]

    std::size_t size() const { return px.size(); }
    bool empty() const { return px.empty(); }

    /// Resize the always-present arrays; optional ones follow only if in use.
    void resize(std::size_t n) {
        px.resize(n); py.resize(n); pz.resize(n);
        vx.resize(n); vy.resize(n); vz.resize(n);
        density.resize(n); id.resize(n);
        if (!pressure.empty()) pressure.resize(n);
        if (!fluid.empty()) fluid.resize(n);
        if (!death.empty()) death.resize(n);
        for (auto& a : state) a.resize(n, 0.f);
    }
    /// Append n particles (arrays uninitialised but for the optional ones)
    /// and return the index of the first. `fluid` is kept (or started, the
    /// earlier particles as fluid 0) when withFluid, the new ones set to
    /// fluidIndex; `death` likewise when withDeath, new ones never dying
    /// (+inf); `pressure` follows if in use. The one way particles are added.
    std::size_t append(std::size_t n, bool withFluid, uint8_t fluidIndex, bool withDeath) {
        const std::size_t base = size();
        resize(base + n);  // optional arrays in use grow too, with zeros
        if (withFluid) {
            fluid.resize(base, 0);  // earlier particles: fluid 0 if the array is new
            fluid.resize(base + n, fluidIndex);
        }
        if (withDeath) {
            death.resize(base, std::numeric_limits<float>::infinity());
            death.resize(base + n, std::numeric_limits<float>::infinity());
        }
        return base;
    }
    void reserve(std::size_t n) {
        px.reserve(n); py.reserve(n); pz.reserve(n);
        vx.reserve(n); vy.reserve(n); vz.reserve(n);
        density.reserve(n); id.reserve(n);
    }
};

/// Axis-aligned box [m].
struct Box3 {
    float min[3] = {0, 0, 0};
    float max[3] = {1, 1, 1};
};

} // namespace sphfx
