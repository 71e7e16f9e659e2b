// Mesh import (assimp) and checks (CGAL): formats, transforms, the broken-
// mesh corpus, and the OpenVDB level set built from an imported mesh.
#include "mesh_field.h"
#include "mesh_import.h"
#include "scene.h"

#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <sstream>
#include <fstream>
#include <numbers>

using namespace sphfx;
namespace fs = std::filesystem;

namespace {
fs::path tmpDir() {
    const fs::path d = fs::temp_directory_path() / ("sphfx_mesh_" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
}
fs::path write(const std::string& name, const std::string& text) {
    const fs::path p = tmpDir() / name;
    std::ofstream(p, std::ios::binary) << text;
    return p;
}

// Unit cube [0,1]^3, outward triangles; `skip` faces (pairs) left out.
std::string cubeObj(int skipFaces = 0, const std::string& extra = "") {
    std::string s = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n";
    const char* faces[] = {"f 1 4 3\nf 1 3 2\n", "f 5 6 7\nf 5 7 8\n", "f 1 2 6\nf 1 6 5\n",
                           "f 4 8 7\nf 4 7 3\n", "f 1 5 8\nf 1 8 4\n", "f 2 3 7\nf 2 7 6\n"};
    for (int i = skipFaces; i < 6; ++i) s += faces[i];
    return s + extra;
}

std::string cubeStl() {
    // the same cube, as ASCII STL (every corner repeated per facet)
    const float v[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    const int t[12][3] = {{0, 3, 2}, {0, 2, 1}, {4, 5, 6}, {4, 6, 7}, {0, 1, 5}, {0, 5, 4},
                          {3, 7, 6}, {3, 6, 2}, {0, 4, 7}, {0, 7, 3}, {1, 2, 6}, {1, 6, 5}};
    std::string s = "solid cube\n";
    for (const auto& f : t) {
        s += " facet normal 0 0 0\n  outer loop\n";
        for (int k = 0; k < 3; ++k)
            s += "   vertex " + std::to_string(v[f[k]][0]) + " " + std::to_string(v[f[k]][1]) + " " +
                 std::to_string(v[f[k]][2]) + "\n";
        s += "  endloop\n endfacet\n";
    }
    return s + "endsolid cube\n";
}

std::string cubePly() {
    std::string s = "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
                    "element face 6\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n";
    // quads, triangulated by the importer
    s += "4 0 3 2 1\n4 4 5 6 7\n4 0 1 5 4\n4 3 7 6 2\n4 0 4 7 3\n4 1 2 6 5\n";
    return s;
}

std::string errorOf(const fs::path& p) {
    try {
        importMesh(p);
    } catch (const MeshError& e) {
        return e.what();
    }
    return "";
}
} // namespace

TEST(MeshImport, ReadsObjStlPlyAsTheSameClosedCube) {
    for (const auto& [name, text] : std::vector<std::pair<std::string, std::string>>{
             {"cube.obj", cubeObj()}, {"cube.stl", cubeStl()}, {"cube.ply", cubePly()}}) {
        const ImportedMesh m = importMesh(write(name, text));
        EXPECT_EQ(m.report.vertices, 8u) << name;  // STL's 36 corners welded
        EXPECT_EQ(m.report.triangles, 12u) << name;
        EXPECT_TRUE(m.report.closed) << name;
        EXPECT_EQ(m.report.boundaryEdges, 0u) << name;
        EXPECT_NEAR(m.report.volume, 1.0, 1e-6) << name;
    }
}

TEST(MeshImport, ReadsGltfAndGlbWithTheNodeTransform) {
    // one triangle-list cube in a glTF whose node scales it by 2: the
    // importer bakes node transforms in.
    const float v[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    const uint16_t t[36] = {0, 3, 2, 0, 2, 1, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
                            3, 7, 6, 3, 6, 2, 0, 4, 7, 0, 7, 3, 1, 2, 6, 1, 6, 5};
    std::string bin(reinterpret_cast<const char*>(v), sizeof v);
    bin.append(reinterpret_cast<const char*>(t), sizeof t);
    std::ofstream(tmpDir() / "cube.bin", std::ios::binary) << bin;
    const std::string gltf = R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],
      "nodes":[{"mesh":0,"scale":[2,2,2]}],
      "meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],
      "buffers":[{"uri":"cube.bin","byteLength":168}],
      "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":96},{"buffer":0,"byteOffset":96,"byteLength":72}],
      "accessors":[{"bufferView":0,"componentType":5126,"count":8,"type":"VEC3","min":[0,0,0],"max":[1,1,1]},
                   {"bufferView":1,"componentType":5123,"count":36,"type":"SCALAR"}]})";
    const ImportedMesh m = importMesh(write("cube.gltf", gltf));
    EXPECT_TRUE(m.report.closed);
    EXPECT_NEAR(m.report.volume, 8.0, 1e-5);
    // the same as binary glTF (GLB): header, JSON chunk, BIN chunk
    std::string json = gltf;
    json.replace(json.find(R"("uri":"cube.bin",)"), std::string(R"("uri":"cube.bin",)").size(), "");
    while (json.size() % 4) json += ' ';
    while (bin.size() % 4) bin += '\0';
    std::string glb;
    auto u32 = [&](uint32_t v) { glb.append(reinterpret_cast<const char*>(&v), 4); };
    u32(0x46546C67);
    u32(2);
    u32(uint32_t(12 + 8 + json.size() + 8 + bin.size()));
    u32(uint32_t(json.size()));
    u32(0x4E4F534A);
    glb += json;
    u32(uint32_t(bin.size()));
    u32(0x004E4942);
    glb += bin;
    const ImportedMesh g = importMesh(write("cube.glb", glb));
    EXPECT_TRUE(g.report.closed);
    EXPECT_NEAR(g.report.volume, 8.0, 1e-5);
}

// FBX (and Collada) written by assimp's own exporter from the OBJ cube.
// ASCII FBX: Debian's assimp 5.2.5 writes binary FBX that its own importer
// rejects ("FBX-Tokenize ... block offset is out of range"; the exporter's
// padding bug, assimp/assimp#4686), so a binary FBX round trip cannot be
// made here; binary FBX from Houdini/Maya goes through the same importer.
TEST(MeshImport, ReadsFbxAndColladaWrittenByAssimp) {
    Assimp::Importer in;
    const aiScene* sc = in.ReadFile(write("cube_src.obj", cubeObj()).string(), aiProcess_Triangulate);
    ASSERT_NE(sc, nullptr);
    Assimp::Exporter out;
    for (const auto& [id, ext] : std::vector<std::pair<std::string, std::string>>{{"fbxa", "fbx"}, {"collada", "dae"}}) {
        const fs::path p = tmpDir() / ("cube_export." + ext);
        ASSERT_EQ(out.Export(sc, id, p.string()), AI_SUCCESS) << id << ": " << out.GetErrorString();
        const ImportedMesh m = importMesh(p);
        EXPECT_TRUE(m.report.closed) << ext;
        EXPECT_EQ(m.report.triangles, 12u) << ext;
        EXPECT_NEAR(std::fabs(m.report.volume), 1.0, 1e-4) << ext;  // FBX may carry a unit scale; a cube of 1 m here
    }
}

TEST(MeshImport, ShotTransformScalesRotatesTranslates) {
    MeshTransform tf;
    tf.scale = {2, 1, 1};
    tf.rotateDegrees = {0, 0, 90};
    tf.translate = {10, 0, 0};
    const ImportedMesh m = importMesh(write("cube_tf.obj", cubeObj()), tf);
    float lo[3] = {1e9, 1e9, 1e9}, hi[3] = {-1e9, -1e9, -1e9};
    for (const auto& v : m.mesh.vertices)
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], v[a]), hi[a] = std::max(hi[a], v[a]);
    // x in [0,2] turned 90 degrees about z goes to y in [0,2]; y in [0,1] to x in [-1,0]; then +10 in x
    EXPECT_NEAR(lo[0], 9.f, 1e-5);
    EXPECT_NEAR(hi[0], 10.f, 1e-5);
    EXPECT_NEAR(lo[1], 0.f, 1e-5);
    EXPECT_NEAR(hi[1], 2.f, 1e-5);
    EXPECT_NEAR(m.report.volume, 2.0, 1e-5);
    EXPECT_FALSE(m.report.reversed);
    tf.scale = {-1, 1, 1};  // a mirror keeps the faces outward
    const ImportedMesh mirrored = importMesh(write("cube_mirror.obj", cubeObj()), tf);
    EXPECT_NEAR(mirrored.report.volume, 1.0, 1e-5);
    EXPECT_FALSE(mirrored.report.reversed);
}

// The broken-mesh corpus: each gives its stated error or report; nothing crashes.
TEST(MeshImport, BrokenMeshCorpus) {
    EXPECT_NE(errorOf(tmpDir() / "missing.obj").find("cannot open mesh file (No such file or directory)"),
              std::string::npos);
    EXPECT_NE(errorOf(write("garbage.stl", std::string("\x01\x02 not a mesh at all \xff\xfe", 24)))
                  .find("cannot read it"),
              std::string::npos)
        << errorOf(write("garbage.stl", "x"));
    EXPECT_NE(errorOf(write("unknown.xyz123", "hello")).find("cannot read it"), std::string::npos);
    EXPECT_NE(errorOf(write("empty.obj", "# nothing\nv 0 0 0\n")).find("no triangles"), std::string::npos)
        << errorOf(write("empty.obj", "# nothing\nv 0 0 0\n"));
    EXPECT_NE(errorOf(write("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")).find("not finite"),
              std::string::npos)
        << errorOf(write("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"));
    EXPECT_NE(errorOf(write("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")).find("zero area"),
              std::string::npos);
    EXPECT_NE(errorOf(fs::temp_directory_path()).find("folder"), std::string::npos);

    const ImportedMesh open = importMesh(write("open.obj", cubeObj(1)));  // the bottom missing
    EXPECT_FALSE(open.report.closed);
    EXPECT_EQ(open.report.boundaryEdges, 4u);

    // a fin on an edge of the cube: three triangles on that edge
    const ImportedMesh fin = importMesh(write("fin.obj", cubeObj(0, "v 0.5 -1 -1\nf 1 2 9\n")));
    EXPECT_FALSE(fin.report.closed);
    EXPECT_EQ(fin.report.nonManifoldEdges, 1u);

    // degenerate triangles (a repeated corner, collinear corners) dropped and counted
    const ImportedMesh deg = importMesh(write("degenerate.obj", cubeObj(0, "v 2 0 0\nf 1 1 2\nf 1 2 9\n")));
    EXPECT_EQ(deg.report.degenerateDropped, 2u);
    EXPECT_TRUE(deg.report.closed);

    // inside-out: reversed and reported, volume positive
    std::string inv = cubeObj();
    for (std::size_t at = inv.find("f "); at != std::string::npos; at = inv.find("f ", at + 1)) {
        const std::size_t end = inv.find('\n', at);
        int a, b, c;
        std::sscanf(inv.c_str() + at, "f %d %d %d", &a, &b, &c);
        inv.replace(at, end - at, "f " + std::to_string(a) + " " + std::to_string(c) + " " + std::to_string(b));
    }
    const ImportedMesh rev = importMesh(write("inverted.obj", inv));
    EXPECT_TRUE(rev.report.reversed);
    EXPECT_NEAR(rev.report.volume, 1.0, 1e-6);
}

// The level set of the committed torus against the analytic torus distance.
TEST(MeshField, TorusLevelSetMatchesAnalyticDistance) {
    const ImportedMesh m = importMesh(fs::path(SPHFX_CONFIGS_DIR) / "geometry/torus.obj");
    ASSERT_TRUE(m.report.closed);
    EXPECT_FALSE(m.report.reversed);
    const double R = 0.25, r = 0.08;
    const double exactV = 2 * std::numbers::pi * std::numbers::pi * R * r * r;
    EXPECT_NEAR(m.report.volume / exactV, 1.0, 0.02);  // 64 x 24 facets lose ~1 %
    const float voxel = 0.005f;
    MeshFieldInfo info;
    auto field = makeMeshLevelSet(m.mesh, voxel, 0.03f, &info);
    auto q = field->query();
    double worst = 0;
    int n = 0;
    for (int i = 0; i < 2000; ++i) {
        // points within 2 cm of the surface, all around
        const double u = 2 * std::numbers::pi * ((i * 0.618034) - std::floor(i * 0.618034));
        const double v = 2 * std::numbers::pi * ((i * 0.414214) - std::floor(i * 0.414214));
        const double d = -0.02 + 0.04 * ((i * 0.732051) - std::floor(i * 0.732051));
        const double rr = r + d;
        const float p[3] = {float((R + rr * std::cos(v)) * std::cos(u)), float(rr * std::sin(v)),
                            float((R + rr * std::cos(v)) * std::sin(u))};
        worst = std::max(worst, std::fabs(q->distance(p) - d));
        float nn[3];
        q->normal(p, nn);
        const double ex[3] = {std::cos(v) * std::cos(u), std::sin(v), std::cos(v) * std::sin(u)};
        EXPECT_GT(nn[0] * ex[0] + nn[1] * ex[1] + nn[2] * ex[2], 0.99);
        ++n;
    }
    std::printf("torus level set: %zu voxels, %.1f MB, built in %.3f s; max |error| %.2f voxel over %d points\n",
                info.activeVoxels, info.bytes / 1e6, info.seconds, worst / voxel, n);
    EXPECT_LT(worst, 0.5 * voxel);
    const float centre[3] = {0, 0, 0}, inTube[3] = {0.25f, 0, 0};
    EXPECT_GT(q->distance(centre), 0.f);  // the hole is outside
    EXPECT_LT(q->distance(inTube), 0.f);
}

TEST(MeshField, FilledTorusHoldsItsVolumeTimesTheFillFraction) {
    const ImportedMesh m = importMesh(fs::path(SPHFX_CONFIGS_DIR) / "geometry/torus.obj");
    const float s = 0.01f;
    Box3 domain;
    for (int a = 0; a < 3; ++a) domain.min[a] = -0.5f, domain.max[a] = 0.5f;
    auto field = makeMeshLevelSet(m.mesh, 0.5f * s, 3 * s);
    for (double fraction : {1.0, 0.5}) {  // half the height of a torus is half its volume
        FillSource f{field, float(-0.08 + fraction * 0.16)};
        ParticleFrame out;
        uint32_t id = 0;
        const std::size_t n = fillShape(f, domain, s, 0, false, out, id);
        const double ratio = n * double(s) * s * s / (m.report.volume * fraction);
        std::printf("torus fill %.1f: %zu particles, N s^3 / (V f) = %.4f\n", fraction, n, ratio);
        EXPECT_NEAR(ratio, 1.0, 0.05);
    }
    // the winding number agrees with the level set on a closed mesh
    WindingNumberField wn(m.mesh);
    FillSource f{std::make_shared<WindingNumberField>(m.mesh)};
    ParticleFrame a, b;
    uint32_t ia = 0, ib = 0;
    fillShape(f, domain, 0.02f, 0, false, a, ia);
    fillShape(FillSource{field}, domain, 0.02f, 0, false, b, ib);
    EXPECT_NEAR(double(a.size()), double(b.size()), 0.01 * b.size());
}

// A lazy level set first used inside a parallel loop (fillShape queries per
// z-slab task) builds once and gives what the eager one gives.
TEST(MeshField, LazyLevelSetBuiltFromInsideAParallelLoop) {
    const ImportedMesh m = importMesh(fs::path(SPHFX_CONFIGS_DIR) / "geometry/torus.obj");
    Box3 domain;
    for (int a = 0; a < 3; ++a) domain.min[a] = -0.5f, domain.max[a] = 0.5f;
    ParticleFrame eager, lazy;
    uint32_t ia = 0, ib = 0;
    fillShape(FillSource{makeMeshLevelSet(m.mesh, 0.005f, 0.03f)}, domain, 0.01f, 0, false, eager, ia);
    auto field = std::make_shared<LazyMeshLevelSet>(m.mesh, 0.005f, 0.03f);
    EXPECT_FALSE(field->built());
    fillShape(FillSource{field}, domain, 0.01f, 0, false, lazy, ib);
    EXPECT_TRUE(field->built());
    EXPECT_EQ(lazy.px, eager.px);
    EXPECT_EQ(lazy.pz, eager.pz);
}

// A torus half outside the box: the level set of the part within reach,
// cut and capped by CGAL, gives the same distances and signs inside the box
// as the whole mesh's (the cut is a band beyond the box), for fewer voxels.
TEST(MeshField, CutToTheDomainKeepsDistancesInsideIt) {
    ImportedMesh m = importMesh(fs::path(SPHFX_CONFIGS_DIR) / "geometry/torus.obj");
    Box3 box;  // x in [0, 0.4]: the torus (x in [-0.33, 0.33]) reaches 0.33 into it
    box.min[0] = 0.f, box.min[1] = -0.2f, box.min[2] = -0.4f;
    box.max[0] = 0.4f, box.max[1] = 0.2f, box.max[2] = 0.4f;
    Box3 reach = box;
    for (int a = 0; a < 3; ++a) reach.min[a] -= 0.04f, reach.max[a] += 0.04f;
    TriangleMesh cut = clipMeshToBox(m.mesh, reach, true);
    const MeshReport cutReport = cleanAndCheck(cut);
    EXPECT_TRUE(cutReport.closed) << "the cut is capped on the box";
    const float voxel = 0.005f;
    MeshFieldInfo whole, part;
    auto fw = makeMeshLevelSet(m.mesh, voxel, 0.03f, &whole);
    auto fp = makeMeshLevelSet(cut, voxel, 0.03f, &part);
    auto qw = fw->query(), qp = fp->query();
    double worst = 0;
    int n = 0, inside = 0;
    for (int i = 0; i < 4000; ++i) {
        const float p[3] = {box.min[0] + (box.max[0] - box.min[0]) * float((i * 0.618034) - std::floor(i * 0.618034)),
                            box.min[1] + (box.max[1] - box.min[1]) * float((i * 0.414214) - std::floor(i * 0.414214)),
                            box.min[2] + (box.max[2] - box.min[2]) * float((i * 0.732051) - std::floor(i * 0.732051))};
        const float dw = qw->distance(p), dp = qp->distance(p);
        if (std::fabs(dw) > 0.025f) {  // beyond the band only the sign is meaningful
            EXPECT_EQ(dw < 0, dp < 0) << p[0] << " " << p[1] << " " << p[2];
            continue;
        }
        worst = std::max(worst, double(std::fabs(dw - dp)));
        inside += dw < 0;
        ++n;
    }
    std::printf("cut torus: %zu of %zu triangles, %zu of %zu voxels; max |difference| %.3g m over %d points in the band "
                "(%d inside)\n",
                cut.triangles.size(), m.mesh.triangles.size(), part.activeVoxels, whole.activeVoxels, worst, n, inside);
    EXPECT_GT(n, 200);
    EXPECT_GT(inside, 50);
    EXPECT_LT(worst, 0.1 * voxel);
    EXPECT_LT(part.activeVoxels, whole.activeVoxels * 3 / 4);
}

// A mesh modelled in millimetres with scale 0.001 is the metre mesh.
TEST(MeshField, MillimetreMeshWithScaleIsTheMetreMesh) {
    std::ifstream in(fs::path(SPHFX_CONFIGS_DIR) / "geometry/torus.obj");
    std::ostringstream mm;
    for (std::string line; std::getline(in, line);) {
        float x, y, z;
        if (std::sscanf(line.c_str(), "v %f %f %f", &x, &y, &z) == 3)
            mm << "v " << x * 1000.0 << " " << y * 1000.0 << " " << z * 1000.0 << "\n";
        else
            mm << line << "\n";
    }
    MeshTransform milli;
    milli.scale = {0.001f, 0.001f, 0.001f};
    const ImportedMesh a = importMesh(fs::path(SPHFX_CONFIGS_DIR) / "geometry/torus.obj");
    const ImportedMesh b = importMesh(write("torus_mm.obj", mm.str()), milli);
    EXPECT_NEAR(b.report.volume / a.report.volume, 1.0, 1e-5);
    // the fields own the grids their queries read: keep them alive
    const auto fa = makeMeshLevelSet(a.mesh, 0.005f, 0.03f), fb = makeMeshLevelSet(b.mesh, 0.005f, 0.03f);
    auto qa = fa->query(), qb = fb->query();
    double worst = 0;
    for (int i = 0; i < 1000; ++i) {
        const float p[3] = {-0.35f + 0.7f * float((i * 0.618034) - std::floor(i * 0.618034)),
                            -0.1f + 0.2f * float((i * 0.414214) - std::floor(i * 0.414214)),
                            -0.35f + 0.7f * float((i * 0.732051) - std::floor(i * 0.732051))};
        worst = std::max(worst, double(std::fabs(qa->distance(p) - qb->distance(p))));
    }
    std::printf("torus in mm with scale 0.001 vs metres: max |distance difference| %.3g m\n", worst);
    EXPECT_LT(worst, 0.01 * 0.005);  // float rounding of the scaled vertices: far below 1 % of a voxel
}
