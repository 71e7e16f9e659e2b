/// @file mesh_field.h
/// @brief A closed triangle mesh as a signed distance (`ShapeField`, sim/
/// scene.h): a narrow-band level set built once with OpenVDB's
/// meshToLevelSet, sampled trilinearly, normals from central differences.
/// Animated colliders do not rebuild it: the step loop moves the query
/// points into the collider's rest frame instead (rigid motion).
#pragma once

#include "mesh.h"
#include "scene.h"

#include <atomic>
#include <memory>
#include <mutex>
#include <string>

namespace sphfx {

struct MeshFieldInfo {
    double seconds = 0;  ///< build time
    double bytes = 0;    ///< grid memory
    std::size_t activeVoxels = 0;
};

/// `bandWidth` [m]: distances are exact at least this far from the surface
/// on both sides (rounded up to whole voxels, at least 3).
std::shared_ptr<const ShapeField> makeMeshLevelSet(const TriangleMesh& mesh, float voxelSize, float bandWidth,
                                                   MeshFieldInfo* info = nullptr);

/// The same level set, built on first use (thread-safe): a shot read by the
/// surfacing stage, `status` or the farm submitter never pays for it.
/// bounds() and band() are known without building; `info()` is filled once
/// built (`built()`).
class LazyMeshLevelSet final : public ShapeField {
public:
    /// `name` ("colliders[0].mesh: torus.obj") prefixes build errors.
    LazyMeshLevelSet(TriangleMesh mesh, float voxelSize, float bandWidth, std::string name = "mesh");
    std::unique_ptr<ShapeQuery> query() const override { return get().query(); }
    Box3 bounds() const override { return bounds_; }
    float band() const override { return band_; }
    double bytes() const override { return built() ? info_.bytes : 0.0; }
    bool built() const { return built_.load(std::memory_order_acquire); }
    const MeshFieldInfo& info() const { return info_; }
    /// Throws GeometryError (out of memory, an OpenVDB failure) naming it.
    const ShapeField& get() const;
    /// Before building: band voxels ~ surface area / voxel^2 x band width in
    /// voxels, and the peak bytes the build needs for them.
    double estimatedVoxels() const { return estimatedVoxels_; }
    double estimatedBytes() const { return estimatedVoxels_ * kBuildBytesPerVoxel; }
    /// Peak bytes per estimated band voxel while meshToVolume builds: 14-15
    /// measured (torus, voxel 1-2 mm: 109 and 787 MB of peak RSS over a check
    /// without the level set, for 7.1 M and 55 M estimated voxels; the
    /// finished grid keeps a third of that).
    static constexpr double kBuildBytesPerVoxel = 20.0;

private:
    mutable TriangleMesh mesh_;  // freed once the grid is built
    float voxel_, bandWidth_, band_;
    Box3 bounds_;
    std::string name_;
    double estimatedVoxels_ = 0;
    mutable std::once_flag once_;
    mutable std::shared_ptr<const ShapeField> field_;
    mutable MeshFieldInfo info_;
    mutable std::atomic<bool> built_{false};
};

} // namespace sphfx
