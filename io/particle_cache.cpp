#include "particle_cache.h"

#include <cmath>
#include <limits>

#include "atomic_file.h"
#include "errors.h"
#include "vdb_file.h"
#include "vdb_uuid.h"

#include <openvdb/openvdb.h>
#include <openvdb/points/PointAttribute.h>
#include <openvdb/points/PointConversion.h>
#include <openvdb/points/PointCount.h>
#include <openvdb/tools/PointIndexGrid.h>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include <mutex>
#include <optional>
#include <stdexcept>

namespace sphfx {

namespace fs = std::filesystem;
namespace vp = openvdb::points;

namespace {
void initOpenVdb() {
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

template <class T>
struct ScalarWrap {  // adapter for populateAttribute over a plain array
    using value_type = T;
    const std::vector<T>& v;
    std::size_t size() const { return v.size(); }
    void get(T& out, std::size_t i) const { out = v[i]; }
    void get(T& out, std::size_t i, openvdb::Index) const { out = v[i]; }
};
struct Vec3Wrap {
    using PosType = openvdb::Vec3f;
    using value_type = openvdb::Vec3f;
    const std::vector<float>&x, &y, &z;
    std::size_t size() const { return x.size(); }
    void getPos(std::size_t i, openvdb::Vec3f& out) const { out = {x[i], y[i], z[i]}; }
    void get(openvdb::Vec3f& out, std::size_t i) const { out = {x[i], y[i], z[i]}; }
    void get(openvdb::Vec3f& out, std::size_t i, openvdb::Index) const { out = {x[i], y[i], z[i]}; }
};
struct IntFromU32 {
    using value_type = int32_t;
    const std::vector<uint32_t>& v;
    std::size_t size() const { return v.size(); }
    void get(int32_t& out, std::size_t i) const { out = int32_t(v[i]); }
    void get(int32_t& out, std::size_t i, openvdb::Index) const { out = int32_t(v[i]); }
};
struct LifeLeft {  // seconds to a particle's death at time t; -1: it never dies
    using value_type = float;
    const std::vector<float>& death;
    double t;
    std::size_t size() const { return death.size(); }
    void get(float& out, std::size_t i) const { out = std::isinf(death[i]) ? -1.f : float(death[i] - t); }
    void get(float& out, std::size_t i, openvdb::Index) const { get(out, i); }
};
struct IntFromU8 {
    using value_type = int32_t;
    const std::vector<uint8_t>& v;
    std::size_t size() const { return v.size(); }
    void get(int32_t& out, std::size_t i) const { out = int32_t(v[i]); }
    void get(int32_t& out, std::size_t i, openvdb::Index) const { out = int32_t(v[i]); }
};

template <class Attr, class Wrap>
void addAttribute(vp::PointDataGrid& grid, const openvdb::tools::PointIndexGrid& index, const char* name,
                  const Wrap& w) {
    vp::appendAttribute<Attr>(grid.tree(), name);
    vp::populateAttribute<vp::PointDataTree, openvdb::tools::PointIndexTree, Wrap>(grid.tree(), index.tree(), name, w);
}
} // namespace

void writeParticleCache(const fs::path& path, const ParticleFrame& p, float voxelSize, const CacheMetadata& meta) {
    initOpenVdb();
    auto xform = openvdb::math::Transform::createLinearTransform(voxelSize);
    Vec3Wrap pos{p.px, p.py, p.pz};
    auto index = openvdb::tools::createPointIndexGrid<openvdb::tools::PointIndexGrid>(pos, *xform);
    auto grid = vp::createPointDataGrid<vp::NullCodec, vp::PointDataGrid>(*index, pos, *xform);
    addAttribute<openvdb::Vec3f>(*grid, *index, "v", Vec3Wrap{p.vx, p.vy, p.vz});
    addAttribute<float>(*grid, *index, "density", ScalarWrap<float>{p.density});
    if (!p.pressure.empty()) addAttribute<float>(*grid, *index, "pressure", ScalarWrap<float>{p.pressure});
    addAttribute<int32_t>(*grid, *index, "id", IntFromU32{p.id});
    if (!p.fluid.empty()) addAttribute<int32_t>(*grid, *index, "fluid", IntFromU8{p.fluid});
    if (!p.death.empty()) addAttribute<float>(*grid, *index, "life_left", LifeLeft{p.death, p.timeSeconds});
    grid->setName("points");
    grid->insertMeta("frame", openvdb::Int32Metadata(meta.frame));
    grid->insertMeta("time", openvdb::DoubleMetadata(meta.timeSeconds));
    grid->insertMeta("particle_count", openvdb::Int64Metadata(int64_t(p.size())));
    for (const auto& [k, v] : meta.strings) grid->insertMeta(k, openvdb::StringMetadata(v));
    for (const auto& [k, v] : meta.numbers) grid->insertMeta(k, openvdb::DoubleMetadata(v));
    writeFileAtomically(path, [&](const fs::path& tmp) { writeVdbFile(tmp, {grid}); });
}

namespace {
/// The particles and metadata of a points grid; OpenVDB throws for a
/// missing attribute or metadata item (the caller names the file).
ParticleFrame decodeCache(const vp::PointDataGrid& grid, CacheMetadata* meta) {
    ParticleFrame out;
    auto leaf0 = grid.tree().cbeginLeaf();
    const bool hasPressure = leaf0 && leaf0->hasAttribute("pressure");
    const bool hasFluid = leaf0 && leaf0->hasAttribute("fluid");
    const bool hasLife = leaf0 && leaf0->hasAttribute("life_left");
    const double time = grid.metaValue<double>("time");
    // Leaves in tree order and where each one's points start in the frame,
    // then every leaf decoded on its own (in parallel): the same order as
    // one pass over the tree, so the frame does not depend on the threads.
    using Leaf = vp::PointDataTree::LeafNodeType;
    std::vector<const Leaf*> leaves;
    std::vector<std::size_t> start{0};
    for (auto leaf = grid.tree().cbeginLeaf(); leaf; ++leaf) {
        leaves.push_back(&*leaf);
        start.push_back(start.back() + std::size_t(leaf->onPointCount()));
    }
    const std::size_t n = start.back();
    for (auto* a : {&out.px, &out.py, &out.pz, &out.vx, &out.vy, &out.vz, &out.density}) a->resize(n);
    out.id.resize(n);
    if (hasPressure) out.pressure.resize(n);
    if (hasFluid) out.fluid.resize(n);
    if (hasLife) out.death.resize(n);
    const openvdb::math::Transform& xform = grid.transform();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 8), [&](const auto& r) {
        for (std::size_t l = r.begin(); l != r.end(); ++l) {
            const Leaf& leaf = *leaves[l];
            vp::AttributeHandle<openvdb::Vec3f> P(leaf.constAttributeArray("P"));
            vp::AttributeHandle<openvdb::Vec3f> V(leaf.constAttributeArray("v"));
            vp::AttributeHandle<float> D(leaf.constAttributeArray("density"));
            vp::AttributeHandle<int32_t> I(leaf.constAttributeArray("id"));
            std::optional<vp::AttributeHandle<float>> Pr, L;
            std::optional<vp::AttributeHandle<int32_t>> F;
            if (hasLife) L.emplace(leaf.constAttributeArray("life_left"));
            if (hasPressure) Pr.emplace(leaf.constAttributeArray("pressure"));
            if (hasFluid) F.emplace(leaf.constAttributeArray("fluid"));
            std::size_t k = start[l];
            for (auto it = leaf.beginIndexOn(); it; ++it, ++k) {
                const openvdb::Vec3d w = xform.indexToWorld(P.get(*it) + it.getCoord().asVec3d());
                const openvdb::Vec3f v = V.get(*it);
                out.px[k] = float(w[0]);
                out.py[k] = float(w[1]);
                out.pz[k] = float(w[2]);
                out.vx[k] = v[0];
                out.vy[k] = v[1];
                out.vz[k] = v[2];
                out.density[k] = D.get(*it);
                out.id[k] = uint32_t(I.get(*it));
                if (Pr) out.pressure[k] = Pr->get(*it);
                if (F) out.fluid[k] = uint8_t(F->get(*it));
                if (L) {
                    const float left = L->get(*it);
                    out.death[k] = left < 0.f ? std::numeric_limits<float>::infinity() : float(time + left);
                }
            }
            if (k != start[l + 1]) throw std::runtime_error("a leaf's point count does not match its voxels");
        }
    });
    if (meta) {
        meta->frame = grid.metaValue<int32_t>("frame");
        meta->timeSeconds = grid.metaValue<double>("time");
        for (auto it = grid.beginMeta(); it != grid.endMeta(); ++it)
            if (it->second->typeName() == openvdb::StringMetadata::staticTypeName())
                meta->strings[it->first] = it->second->str();
    }
    out.frame = grid.metaValue<int32_t>("frame");
    out.timeSeconds = grid.metaValue<double>("time");
    return out;
}
} // namespace

ParticleFrame readParticleCache(const fs::path& path, CacheMetadata* meta) {
    initOpenVdb();
    if (!fs::exists(path)) throw IoError(fmt::format("{}: particle cache does not exist", path.string()));
    // OpenVDB does not notice every cut: a cache one byte short read without
    // an error (the truncation test found it). The header UUID is the hash
    // of the content (vdb_uuid.h), so any cut or change shows; hashing a
    // 264 MB frame costs 0.08-0.13 s from the page cache.
    if (!hasContentUuid(path))
        throw IoError(fmt::format("{}: not a complete sphfx particle cache (its content does not match the hash in "
                                  "its header: cut short, or changed after sphfx wrote it)",
                                  path.string()));
    vp::PointDataGrid::Ptr grid;
    try {
        openvdb::io::File file(path.string());
        file.open(/*delayLoad=*/false);  // read it all now: a truncated file fails here, not later
        openvdb::GridBase::Ptr base = file.readGrid("points");
        file.close();
        grid = openvdb::gridPtrCast<vp::PointDataGrid>(base);
    } catch (const std::exception& e) {
        throw IoError(fmt::format("{}: cannot read particle cache ({})", path.string(), e.what()));
    }
    if (!grid) throw IoError(fmt::format("{}: grid 'points' is not a PointDataGrid", path.string()));
    try {
        return decodeCache(*grid, meta);
    } catch (const std::exception& e) {
        throw IoError(fmt::format("{}: not a complete sphfx particle cache ({})", path.string(), e.what()));
    }
}

} // namespace sphfx
