// Surfacing outputs: the VDB reads back with the grids a renderer expects,
// the OBJ is a triangle mesh with normals.
#include "atomic_file.h"
#include "errors.h"
#include "particle_cache.h"
#include "surface_io.h"
#include "surfacer.h"
#include "vdb_file.h"
#include "vdb_uuid.h"

#include <assimp/Importer.hpp>
#include <assimp/scene.h>
#include <gtest/gtest.h>
#include <tbb/task_arena.h>
#include <openvdb/points/PointConversion.h>
#include <openvdb/tools/Interpolation.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>

using namespace sphfx;
namespace fs = std::filesystem;

namespace {
/// f() throws an IoError whose message contains `text`.
template <class F>
void expectIoError(F&& f, const std::string& text) {
    try {
        f();
        ADD_FAILURE() << "no IoError (expected one with: " << text << ")";
    } catch (const IoError& e) {
        EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
}
ParticleFrame ball(float s, float radius) {
    ParticleFrame p;
    const int n = int(radius / s) + 1;
    for (int i = -n; i <= n; ++i)
        for (int j = -n; j <= n; ++j)
            for (int k = -n; k <= n; ++k) {
                if (float(i * i + j * j + k * k) * s * s > radius * radius) continue;
                p.px.push_back(0.5f + i * s);
                p.py.push_back(0.2f + j * s);
                p.pz.push_back(-0.1f + k * s);
                p.vx.push_back(0.f);
                p.vy.push_back(-2.f);
                p.vz.push_back(0.f);
                p.density.push_back(1000.f);
                p.id.push_back(uint32_t(p.id.size()));
            }
    return p;
}
/// Surfacing of ball(0.01, ...): two voxels per spacing, R = 2 s.
SurfaceParams ballParams(bool velocity) {
    SurfaceParams sp;
    sp.particleSpacing = 0.01f;
    sp.kernelRadius = 0.02f;
    sp.voxelSize = 0.005f;
    sp.velocity = velocity;
    return sp;
}
} // namespace

TEST(SurfaceIo, VdbReadsBackWithNamesClassesTransformsAndCounts) {
    const fs::path dir = fs::temp_directory_path() / ("sphfx_sio_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    const SurfaceParams sp = ballParams(true);
    const SurfaceResult r = surfaceParticles(ball(0.01f, 0.06f), sp);
    writeSurfaceVdb(dir / "surface.0042.vdb", r, {42, 1.75, "cache/particles.0042.vdb"});
    writeObj(dir / "surface.0042.obj", r.mesh, {42, 1.75, "cache/particles.0042.vdb"});
    openvdb::io::File f((dir / "surface.0042.vdb").string());
    f.open();
    auto grids = f.getGrids();
    f.close();
    ASSERT_EQ(grids->size(), 3u);
    std::map<std::string, openvdb::GridBase::Ptr> byName;
    for (auto& g : *grids) byName[g->getName()] = g;
    ASSERT_TRUE(byName.count("density") && byName.count("surface") && byName.count("vel"));
    EXPECT_EQ(byName["density"]->getGridClass(), openvdb::GRID_FOG_VOLUME);
    EXPECT_EQ(byName["surface"]->getGridClass(), openvdb::GRID_LEVEL_SET);
    for (auto& [name, g] : byName) {
        EXPECT_NEAR(g->voxelSize()[0], 0.005, 1e-9) << name;
        EXPECT_EQ(g->metaValue<int32_t>("frame"), 42) << name;
        EXPECT_DOUBLE_EQ(g->metaValue<double>("time"), 1.75) << name;
        EXPECT_EQ(g->metaValue<std::string>("source_cache"), "cache/particles.0042.vdb") << name;
    }
    EXPECT_EQ(byName["density"]->activeVoxelCount(), r.density->activeVoxelCount());
    EXPECT_EQ(byName["surface"]->activeVoxelCount(), r.levelSet->activeVoxelCount());
    EXPECT_GT(r.levelSet->activeVoxelCount(), 0u);
    // world position: the density's active bbox is around the ball centre
    const openvdb::CoordBBox bb = byName["density"]->evalActiveVoxelBoundingBox();
    const openvdb::Vec3d c = byName["density"]->indexToWorld(bb.getCenter());
    EXPECT_NEAR(c[0], 0.5, 0.01);
    EXPECT_NEAR(c[1], 0.2, 0.01);
    EXPECT_NEAR(c[2], -0.1, 0.01);
    // the level set is a signed distance in metres: ~0 at mesh vertices,
    // negative at the ball's centre
    auto ls = openvdb::gridPtrCast<openvdb::FloatGrid>(byName["surface"]);
    openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> samp(*ls);
    for (std::size_t i = 0; i < r.mesh.vertices.size(); i += 17) {
        const auto& v = r.mesh.vertices[i];
        EXPECT_NEAR(samp.wsSample(openvdb::Vec3d(v[0], v[1], v[2])), 0.0, 0.5 * sp.voxelSize);
    }
    EXPECT_LT(samp.wsSample(openvdb::Vec3d(0.5, 0.2, -0.1)), 0.0);
    // OBJ: v, vn, f counts match the mesh; faces are triangles
    std::ifstream obj(dir / "surface.0042.obj");
    std::size_t v = 0, vn = 0, faces = 0;
    for (std::string line; std::getline(obj, line);) {
        if (line.rfind("v ", 0) == 0) ++v;
        else if (line.rfind("vn ", 0) == 0) ++vn;
        else if (line.rfind("f ", 0) == 0) {
            ++faces;
            std::istringstream ss(line.substr(2));
            int corners = 0;
            for (std::string t; ss >> t;) ++corners;
            ASSERT_EQ(corners, 3);
        }
    }
    EXPECT_EQ(v, r.mesh.vertices.size());
    EXPECT_EQ(vn, r.mesh.normals.size());
    EXPECT_EQ(faces, r.mesh.triangles.size());
    fs::remove_all(dir);
}

TEST(SurfaceIo, PlyReadsBackWithNormalsVelocitiesAndFaces) {
    const fs::path dir = fs::temp_directory_path() / ("sphfx_ply_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    const SurfaceParams sp = ballParams(true);
    const SurfaceResult r = surfaceParticles(ball(0.01f, 0.05f), sp);
    ASSERT_FALSE(r.mesh.empty());
    writeMesh(dir / "s.0001.ply", r.mesh, {1, 0.5, "c.vdb"});
    std::ifstream in(dir / "s.0001.ply", std::ios::binary);
    std::vector<std::string> header;
    for (std::string l; std::getline(in, l) && l != "end_header";) header.push_back(l);
    const std::vector<std::string> expect = {
        "ply", "format binary_little_endian 1.0", "comment sphfx surface: frame 1 time 0.5 source c.vdb",
        "element vertex " + std::to_string(r.mesh.vertices.size()), "property float x", "property float y",
        "property float z", "property float nx", "property float ny", "property float nz", "property float vx",
        "property float vy", "property float vz", "element face " + std::to_string(r.mesh.triangles.size()),
        "property list uchar int vertex_indices"};
    EXPECT_EQ(header, expect);
    for (std::size_t i = 0; i < r.mesh.vertices.size(); ++i) {
        float q[9];
        in.read(reinterpret_cast<char*>(q), sizeof q);
        ASSERT_TRUE(in);
        for (int a = 0; a < 3; ++a) {
            ASSERT_EQ(q[a], r.mesh.vertices[i][a]);
            ASSERT_EQ(q[3 + a], r.mesh.normals[i][a]);
            ASSERT_EQ(q[6 + a], r.mesh.velocities[i][a]);
        }
        ASSERT_NEAR(q[7], -2.f, 0.02f);  // the ball falls at 2 m/s
    }
    for (const auto& t : r.mesh.triangles) {
        unsigned char count = 0;
        int32_t idx[3];
        in.read(reinterpret_cast<char*>(&count), 1);
        in.read(reinterpret_cast<char*>(idx), sizeof idx);
        ASSERT_TRUE(in);
        ASSERT_EQ(count, 3);
        for (int a = 0; a < 3; ++a) ASSERT_EQ(uint32_t(idx[a]), t[a]);
    }
    EXPECT_EQ(in.peek(), std::ifstream::traits_type::eof());
    EXPECT_THROW(writeMesh(dir / "s.0001.stl", r.mesh, {1, 0.5, "c.vdb"}), IoError);
    fs::remove_all(dir);
}

TEST(SurfaceIo, ReadMeshGivesBackWhatEitherFormatWrote) {
    const fs::path dir = fs::temp_directory_path() / ("sphfx_rm_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    const SurfaceResult r = surfaceParticles(ball(0.01f, 0.05f), ballParams(true));
    ASSERT_FALSE(r.mesh.empty());
    for (const char* name : {"s.obj", "s.ply"}) {
        writeMesh(dir / name, r.mesh, {1, 0.5, "c.vdb"});
        const TriangleMesh back = readMesh(dir / name);
        EXPECT_EQ(back.vertices, r.mesh.vertices) << name;  // OBJ: shortest round-trip decimals
        EXPECT_EQ(back.normals, r.mesh.normals) << name;
        EXPECT_EQ(back.triangles, r.mesh.triangles) << name;
        EXPECT_EQ(back.velocities.empty(), std::string(name) == "s.obj") << name;
        if (!back.velocities.empty()) {
            EXPECT_EQ(back.velocities, r.mesh.velocities);
        }
        fs::resize_file(dir / name, fs::file_size(dir / name) - 20);  // a truncated file is an error, not a mesh
        EXPECT_THROW(readMesh(dir / name), IoError) << name;
    }
    EXPECT_THROW(readMesh(dir / "missing.obj"), IoError);
    fs::remove_all(dir);
}

TEST(SurfaceIo, LargeObjIsWrittenInParallelBlocksInOrder) {
    // 530,000 vertices (more than one batch of 32 blocks of 16,384 lines)
    // and 40,000 triangles: the OBJ writer formats blocks of lines in
    // parallel, in several batches. Reading it back gives the mesh
    // exactly, and one and two threads write the same bytes.
    const fs::path dir = fs::temp_directory_path() / ("sphfx_big_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    TriangleMesh m;
    const std::size_t nv = 530000;
    uint32_t h = 12345;
    auto next = [&] { return h = h * 1664525u + 1013904223u; };
    for (std::size_t i = 0; i < nv; ++i) {
        m.vertices.push_back({float(next() >> 8) * 1e-6f, -float(next() >> 9) * 1e-7f, float(i) * 1e-3f});
        m.normals.push_back({0.f, float(next() >> 8) / 16777216.f, -1.f});
    }
    for (std::size_t k = 0; k < 40000; ++k)
        m.triangles.push_back({uint32_t(next() % nv), uint32_t(next() % nv), uint32_t(k % nv)});
    tbb::task_arena(1).execute([&] { writeObj(dir / "one.obj", m, {1, 0.5, "c.vdb"}); });
    tbb::task_arena(2).execute([&] { writeObj(dir / "two.obj", m, {1, 0.5, "c.vdb"}); });
    std::ifstream a(dir / "one.obj", std::ios::binary), b(dir / "two.obj", std::ios::binary);
    const std::string sa((std::istreambuf_iterator<char>(a)), {}), sb((std::istreambuf_iterator<char>(b)), {});
    EXPECT_GT(sa.size(), 20u << 20);  // 28 MB here
    EXPECT_TRUE(sa == sb);
    const TriangleMesh back = readMesh(dir / "two.obj");
    EXPECT_EQ(back.vertices, m.vertices);
    EXPECT_EQ(back.normals, m.normals);
    EXPECT_EQ(back.triangles, m.triangles);
    fs::remove_all(dir);
}

TEST(SurfaceIo, SameFrameGivesIdenticalFiles) {
    const fs::path dir = fs::temp_directory_path() / ("sphfx_sio2_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    const SurfaceParams sp = ballParams(false);
    const ParticleFrame p = ball(0.01f, 0.05f);
    auto slurp = [](const fs::path& f) {
        std::ifstream in(f, std::ios::binary);
        return std::string((std::istreambuf_iterator<char>(in)), {});
    };
    std::string obj[2], vdb[2];
    for (int k = 0; k < 2; ++k) {
        const SurfaceResult r = surfaceParticles(p, sp);
        writeObj(dir / "s.obj", r.mesh, {1, 0.0, "c.vdb"});
        writeSurfaceVdb(dir / "s.vdb", r, {1, 0.0, "c.vdb"});
        obj[k] = slurp(dir / "s.obj");
        vdb[k] = slurp(dir / "s.vdb");
    }
    EXPECT_FALSE(obj[0].empty());
    EXPECT_EQ(obj[0], obj[1]);
    EXPECT_EQ(vdb[0], vdb[1]);
    fs::remove_all(dir);
}

// A points grid that is not a complete sphfx cache (here: no attributes, no
// time metadata) is an IoError naming the file, not an OpenVDB exception.
TEST(ParticleCacheRead, OpenVdbFailuresAreIoErrorsNamingTheFile) {
    openvdb::initialize();
    const fs::path path = fs::temp_directory_path() / ("sphfx_incomplete_" + std::to_string(::getpid()) + ".vdb");
    std::vector<openvdb::Vec3f> pos{{0.f, 0.f, 0.f}, {0.1f, 0.f, 0.f}};
    const openvdb::points::PointAttributeVector<openvdb::Vec3f> wrapper(pos);
    auto transform = openvdb::math::Transform::createLinearTransform(0.5);
    auto index = openvdb::tools::createPointIndexGrid<openvdb::tools::PointIndexGrid>(wrapper, *transform);
    auto grid = openvdb::points::createPointDataGrid<openvdb::points::NullCodec, openvdb::points::PointDataGrid>(
        *index, wrapper, *transform);
    grid->setName("points");
    openvdb::io::File(path.string()).write({grid});
    expectIoError([&] { readParticleCache(path); }, path.string() + ": not a complete sphfx particle cache");
    fs::remove(path);
}

// OpenVDB's io::File::write never checks its stream: on a full disk the
// sim stage renamed a cut-short particle cache into place (found filling a
// 3 MiB tmpfs; `sphfx surface` then read "cannot read particle cache
// (KeyError: Map)"). writeVdbFile writes the same bytes and fails loudly.
TEST(SurfaceIo, AVdbWriteThatFailsIsAnErrorAndAGoodOneIsIoFilesBytes) {
    openvdb::initialize();
    std::vector<openvdb::Vec3f> pos;
    for (int i = 0; i < 20000; ++i) pos.emplace_back(0.01f * float(i % 37), 0.013f * float(i % 101), 0.0007f * float(i));
    const openvdb::points::PointAttributeVector<openvdb::Vec3f> wrapper(pos);
    auto transform = openvdb::math::Transform::createLinearTransform(0.05);
    auto index = openvdb::tools::createPointIndexGrid<openvdb::tools::PointIndexGrid>(wrapper, *transform);
    auto grid = openvdb::points::createPointDataGrid<openvdb::points::NullCodec, openvdb::points::PointDataGrid>(
        *index, wrapper, *transform);
    grid->setName("points");
    // /dev/full: every write fails with ENOSPC, as on a full disk.
    expectIoError([&] { writeVdbFile("/dev/full", {grid}); }, "/dev/full: write failed (No space left on device)");
    const fs::path d = fs::temp_directory_path() / ("sphfx_vdbfile_" + std::to_string(::getpid()));
    fs::create_directories(d);
    writeVdbFile(d / "ours.vdb", {grid});
    openvdb::io::File(( d / "theirs.vdb").string()).write({grid});
    stampContentUuid(d / "theirs.vdb");
    auto bytes = [](const fs::path& f) {
        std::ifstream in(f, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    EXPECT_GT(bytes(d / "ours.vdb").size(), 100000u);
    EXPECT_EQ(bytes(d / "ours.vdb"), bytes(d / "theirs.vdb"));
    EXPECT_TRUE(hasContentUuid(d / "ours.vdb"));
    fs::remove_all(d);
}

// The error names the frame's file, not the temporary one beside it
// (".particles.0002.vdb.tmp.10864: write failed"), and leaves neither.
TEST(SurfaceIo, AFailedAtomicWriteNamesTheTargetAndLeavesNothing) {
    const fs::path d = fs::temp_directory_path() / ("sphfx_atomicfail_" + std::to_string(::getpid()));
    fs::create_directories(d);
    expectIoError([&] {
        writeFileAtomically(d / "particles.0002.vdb", [](const fs::path& tmp) {
            std::ofstream(tmp) << "half";
            throw IoError(tmp.string() + ": write failed (No space left on device)");
        });
    }, (d / "particles.0002.vdb").string() + ": write failed (No space left on device)");
    EXPECT_TRUE(fs::is_empty(d));
    fs::remove_all(d);
}

// outputs.points: every particle of a frame as a PLY point cloud, for
// renderers that cannot read the cache's VDB points (Blender). Read back by
// our reader (every array) and by assimp's PLY loader, which knows nothing
// of sphfx: a third-party reader sees the same particles.
TEST(SurfaceIo, PointsPlyCarriesEveryParticleAndAnotherReaderOpensIt) {
    ParticleFrame p = ball(0.01f, 0.05f);
    const std::size_t n = p.size();
    p.pressure.resize(n);
    p.fluid.resize(n);
    p.death.resize(n);
    const double t = 0.75;
    for (std::size_t i = 0; i < n; ++i) {
        p.vx[i] = 0.1f * float(i % 7);
        p.pressure[i] = 3.5f * float(i);
        p.fluid[i] = uint8_t(i % 2);
        p.death[i] = i % 3 ? float(t + 0.01 * double(i)) : std::numeric_limits<float>::infinity();
        p.id[i] = uint32_t(1000 + 3 * i);
    }
    const fs::path path = fs::temp_directory_path() / ("sphfx_points_" + std::to_string(::getpid()) + ".ply");
    writePointsPly(path, p, SurfaceMetadata{7, t, "cache/particles.0007.vdb"});
    {
        std::ifstream in(path, std::ios::binary);
        std::string header, l;
        while (std::getline(in, l) && l != "end_header") header += l + "\n";
        EXPECT_NE(header.find("element vertex " + std::to_string(n) + "\n"), std::string::npos) << header;
        EXPECT_NE(header.find("property float vx\nproperty float vy\nproperty float vz\nproperty float density\n"
                              "property float pressure\nproperty int id\nproperty uchar fluid\nproperty float life_left\n"),
                  std::string::npos)
            << header;
        EXPECT_EQ(header.find("element face"), std::string::npos);
    }
    double time = 0;
    const ParticleFrame q = readPointsPly(path, &time);
    EXPECT_EQ(time, t);
    ASSERT_EQ(q.size(), n);
    EXPECT_EQ(q.px, p.px);
    EXPECT_EQ(q.py, p.py);
    EXPECT_EQ(q.pz, p.pz);
    EXPECT_EQ(q.vx, p.vx);
    EXPECT_EQ(q.vy, p.vy);
    EXPECT_EQ(q.vz, p.vz);
    EXPECT_EQ(q.density, p.density);
    EXPECT_EQ(q.pressure, p.pressure);
    EXPECT_EQ(q.id, p.id);
    EXPECT_EQ(q.fluid, p.fluid);
    for (std::size_t i = 0; i < n; ++i) {
        if (std::isinf(p.death[i])) EXPECT_TRUE(std::isinf(q.death[i])) << i;
        else EXPECT_NEAR(q.death[i], p.death[i], 1e-6) << i;
    }
    Assimp::Importer importer;
    const aiScene* scene = importer.ReadFile(path.string(), 0);
    ASSERT_NE(scene, nullptr) << importer.GetErrorString();
    ASSERT_EQ(scene->mNumMeshes, 1u);
    const aiMesh* m = scene->mMeshes[0];
    ASSERT_EQ(m->mNumVertices, n);
    std::size_t same = 0;
    for (std::size_t i = 0; i < n; ++i)
        same += m->mVertices[i].x == p.px[i] && m->mVertices[i].y == p.py[i] && m->mVertices[i].z == p.pz[i];
    EXPECT_EQ(same, n);
    // without the optional arrays: only the properties the frame has
    ParticleFrame plain = ball(0.01f, 0.03f);
    writePointsPly(path, plain, SurfaceMetadata{1, 0.0, "c.vdb"});
    const ParticleFrame r = readPointsPly(path);
    EXPECT_EQ(r.px, plain.px);
    EXPECT_TRUE(r.pressure.empty() && r.fluid.empty() && r.death.empty());
    // a cut file is an error naming it
    fs::resize_file(path, fs::file_size(path) - 5);
    expectIoError([&] { readPointsPly(path); }, path.string() + ": not an sphfx PLY point file");
    fs::remove(path);
}
