#include "mesh_field.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/MeshToVolume.h>

#include <tbb/task_arena.h>

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <cstdlib>

namespace sphfx {

namespace {

class LevelSetQuery final : public ShapeQuery {
public:
    LevelSetQuery(const openvdb::FloatGrid& g, float voxel, const openvdb::Vec3d& origin)
        : acc_(g.tree()), inv_(1.0f / voxel), voxel_(voxel), origin_(origin) {}
    float distance(const float p[3]) override {
        const openvdb::Vec3R ijk((p[0] - origin_[0]) * inv_, (p[1] - origin_[1]) * inv_, (p[2] - origin_[2]) * inv_);
        return openvdb::tools::BoxSampler::sample(acc_, ijk);
    }
    void normal(const float p[3], float n[3]) override {
        const float e = 0.5f * voxel_;
        float l = 0;
        for (int a = 0; a < 3; ++a) {
            float lo[3] = {p[0], p[1], p[2]}, hi[3] = {p[0], p[1], p[2]};
            lo[a] -= e;
            hi[a] += e;
            n[a] = distance(hi) - distance(lo);
            l += n[a] * n[a];
        }
        l = std::sqrt(l);
        for (int a = 0; a < 3; ++a) n[a] = l > 0 ? n[a] / l : 0.f;
    }

private:
    openvdb::FloatGrid::ConstUnsafeAccessor acc_;
    float inv_, voxel_;
    openvdb::Vec3d origin_;
};

class MeshLevelSet final : public ShapeField {
public:
    MeshLevelSet(openvdb::FloatGrid::Ptr g, float voxel, float band, Box3 bounds)
        : grid_(std::move(g)), voxel_(voxel), band_(band), bounds_(bounds) {}
    std::unique_ptr<ShapeQuery> query() const override {
        // meshToLevelSet puts voxel centres at integer index coordinates.
        return std::make_unique<LevelSetQuery>(*grid_, voxel_, openvdb::Vec3d(0, 0, 0));
    }
    Box3 bounds() const override { return bounds_; }
    float band() const override { return band_; }
    double bytes() const override { return double(grid_->memUsage()); }

private:
    openvdb::FloatGrid::Ptr grid_;
    float voxel_, band_;
    Box3 bounds_;
};

} // namespace

namespace {
float halfWidthVoxels(float voxelSize, float bandWidth) { return std::max(3.f, std::ceil(bandWidth / voxelSize)); }
} // namespace

LazyMeshLevelSet::LazyMeshLevelSet(TriangleMesh mesh, float voxelSize, float bandWidth, std::string name)
    : mesh_(std::move(mesh)),
      voxel_(voxelSize),
      bandWidth_(bandWidth),
      band_((halfWidthVoxels(voxelSize, bandWidth) - 1) * voxelSize),
      bounds_(boundsOf(mesh_)),
      name_(std::move(name)) {
    // the band is 2 x halfWidth voxels thick around the surface
    const double v = voxelSize;
    estimatedVoxels_ = surfaceArea(mesh_) / (v * v) * 2.0 * halfWidthVoxels(voxelSize, bandWidth);
}

const ShapeField& LazyMeshLevelSet::get() const {
    // First use may come from inside a parallel loop's task. The build runs
    // isolated: while it waits for its own parallel work this thread takes
    // no other task of that loop (which could call get() again and wait on
    // the once_flag it holds). Threads that arrive meanwhile wait here.
    std::call_once(once_, [&] {
        try {
            // OpenVDB's meshToVolume does not survive running out of memory:
            // a tree destructor allocates while the bad_alloc unwinds, and
            // the program terminates (seen in expandNarrowband). So ask for
            // the estimated peak first (address space only, nothing touched):
            // if that fails, nothing has started and the error is ours.
            if (void* headroom = std::malloc(std::size_t(estimatedBytes()) + 1)) std::free(headroom);
            else throw std::bad_alloc();
            tbb::this_task_arena::isolate([&] {
                field_ = makeMeshLevelSet(mesh_, voxel_, bandWidth_, &info_);
                mesh_ = {};  // the grid is all a query needs
            });
        } catch (const std::bad_alloc&) {
            throw GeometryError(fmt::format("{}: out of memory building its level set (~{:.3g} voxels, ~{:.1f} MiB "
                                            "estimated for the build); use a larger voxel_size, or run where more "
                                            "memory is free (SPHFX_MEMORY_LIMIT: what this job may really use)",
                                            name_, estimatedVoxels_, estimatedBytes() / (1024.0 * 1024.0)));
        } catch (const std::exception& e) {
            throw GeometryError(fmt::format("{}: cannot build its level set (OpenVDB: {})", name_, e.what()));
        }
        built_.store(true, std::memory_order_release);
    });
    return *field_;
}

std::shared_ptr<const ShapeField> makeMeshLevelSet(const TriangleMesh& mesh, float voxelSize, float bandWidth,
                                                   MeshFieldInfo* info) {
    openvdb::initialize();
    const auto t0 = std::chrono::steady_clock::now();
    const auto xform = openvdb::math::Transform::createLinearTransform(voxelSize);
    std::vector<openvdb::Vec3s> points;
    points.reserve(mesh.vertices.size());
    const Box3 b = boundsOf(mesh);
    for (const auto& v : mesh.vertices) points.emplace_back(v[0] / voxelSize, v[1] / voxelSize, v[2] / voxelSize);  // index space
    std::vector<openvdb::Vec3I> tris;
    tris.reserve(mesh.triangles.size());
    for (const auto& t : mesh.triangles) tris.emplace_back(t[0], t[1], t[2]);
    const float halfWidth = halfWidthVoxels(voxelSize, bandWidth);
    openvdb::tools::QuadAndTriangleDataAdapter<openvdb::Vec3s, openvdb::Vec3I> adapter(points, tris);
    auto grid = openvdb::tools::meshToVolume<openvdb::FloatGrid>(adapter, *xform, halfWidth, halfWidth);
    if (info) {
        info->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        info->bytes = double(grid->memUsage());
        info->activeVoxels = grid->activeVoxelCount();
    }
    return std::make_shared<MeshLevelSet>(grid, voxelSize, (halfWidth - 1) * voxelSize, b);
}

} // namespace sphfx
