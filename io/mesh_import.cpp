#include "mesh_import.h"

#include "scene.h"

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <fmt/format.h>

#include <cerrno>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <unordered_map>

namespace sphfx {

namespace fs = std::filesystem;

namespace {
struct PosHash {
    std::size_t operator()(const std::array<float, 3>& p) const {
        std::size_t h = 0;
        for (float c : p) {
            uint32_t u;
            std::memcpy(&u, &c, 4);
            h = h * 0x9E3779B97F4A7C15ull + u;
        }
        return h;
    }
};
} // namespace

MeshReport cleanAndCheck(TriangleMesh& mesh) {
    MeshReport r;
    // Weld by exact position (+0 and -0 are one point).
    std::unordered_map<std::array<float, 3>, uint32_t, PosHash> index;
    std::vector<std::array<float, 3>> verts;
    std::vector<uint32_t> remap(mesh.vertices.size());
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
        auto v = mesh.vertices[i];
        for (float& c : v) c = c == 0.f ? 0.f : c;
        auto [it, inserted] = index.emplace(v, uint32_t(verts.size()));
        if (inserted) verts.push_back(v);
        remap[i] = it->second;
    }
    std::vector<std::array<uint32_t, 3>> tris;
    tris.reserve(mesh.triangles.size());
    for (auto t : mesh.triangles) {
        for (auto& k : t) k = remap[k];
        const auto &a = verts[t[0]], &b = verts[t[1]], &c = verts[t[2]];
        const double u[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
        const double v[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
        const double n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
        if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || n[0] * n[0] + n[1] * n[1] + n[2] * n[2] == 0.0) {
            ++r.degenerateDropped;
            continue;
        }
        tris.push_back(t);
    }
    // Keep only the vertices a triangle uses: CGAL's orientation test
    // requires a valid polygon mesh, and an isolated vertex (left by a
    // dropped triangle) is not one.
    std::vector<uint32_t> used(verts.size(), UINT32_MAX);
    mesh.vertices.clear();
    for (auto& t : tris)
        for (auto& k : t) {
            if (used[k] == UINT32_MAX) {
                used[k] = uint32_t(mesh.vertices.size());
                mesh.vertices.push_back(verts[k]);
            }
            k = used[k];
        }
    mesh.triangles = std::move(tris);
    mesh.normals.clear();
    r.vertices = mesh.vertices.size();
    r.triangles = mesh.triangles.size();
    if (!mesh.triangles.empty()) checkWithCgal(mesh, r);
    return r;
}

namespace {
/// Distance from a point to a box (0 inside).
double distanceToBox(const std::array<float, 3>& p, const Box3& b) {
    double d2 = 0;
    for (int a = 0; a < 3; ++a) {
        const double e = std::max({double(b.min[a]) - p[std::size_t(a)], 0.0, double(p[std::size_t(a)]) - b.max[a]});
        d2 += e * e;
    }
    return std::sqrt(d2);
}

ImportedMesh importChecked(const fs::path& file, const MeshTransform& tf, const Box3* reach);
} // namespace

ImportedMesh importMesh(const fs::path& file, const MeshTransform& tf, const Box3* reach) {
    try {
        return importChecked(file, tf, reach);
    } catch (const MeshError&) {
        throw;
    } catch (const std::bad_alloc&) {
        throw MeshError(fmt::format("{}: out of memory while reading and checking the mesh", file.string()));
    } catch (const std::exception& e) {
        throw MeshError(fmt::format("{}: the mesh could not be read or checked ({})", file.string(), e.what()));
    }
}

namespace {
ImportedMesh importChecked(const fs::path& file, const MeshTransform& tf, const Box3* reach) {
    {
        std::ifstream probe(file, std::ios::binary);
        if (!probe) throw MeshError(fmt::format("{}: cannot open mesh file ({})", file.string(), std::strerror(errno)));
        if (fs::is_directory(file)) throw MeshError(fmt::format("{}: is a folder, not a mesh file", file.string()));
    }
    Assimp::Importer importer;
    importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    const aiScene* scene = importer.ReadFile(file.string(), aiProcess_Triangulate | aiProcess_PreTransformVertices |
                                                                aiProcess_SortByPType | aiProcess_ValidateDataStructure);
    if (!scene) {
        const std::string why = importer.GetErrorString();
        if (why.find("no faces") != std::string::npos || why.find("no meshes") != std::string::npos)
            throw MeshError(fmt::format("{}: the mesh has no triangles (assimp: {})", file.string(), why));
        throw MeshError(fmt::format("{}: the mesh importer (assimp) cannot read it: {}", file.string(),
                                    why));
    }
    ImportedMesh out;
    TriangleMesh& m = out.mesh;
    float R[3][3];
    eulerDegreesToMatrix(tf.rotateDegrees.data(), R);
    for (unsigned k = 0; k < scene->mNumMeshes; ++k) {
        const aiMesh* am = scene->mMeshes[k];
        if (!(am->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
        const uint32_t base = uint32_t(m.vertices.size());
        for (unsigned v = 0; v < am->mNumVertices; ++v) {
            const aiVector3D& p = am->mVertices[v];
            if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
                throw MeshError(fmt::format("{}: vertex {} of mesh {} is not finite ({}, {}, {})", file.string(), v, k,
                                            p.x, p.y, p.z));
            const float s[3] = {p.x * tf.scale[0], p.y * tf.scale[1], p.z * tf.scale[2]};
            std::array<float, 3> w;
            for (int i = 0; i < 3; ++i) w[i] = R[i][0] * s[0] + R[i][1] * s[1] + R[i][2] * s[2] + tf.translate[i];
            m.vertices.push_back(w);
        }
        for (unsigned f = 0; f < am->mNumFaces; ++f) {
            const aiFace& face = am->mFaces[f];
            if (face.mNumIndices != 3) continue;
            m.triangles.push_back({base + face.mIndices[0], base + face.mIndices[1], base + face.mIndices[2]});
        }
    }
    const std::size_t raw = m.triangles.size();
    if (raw == 0) throw MeshError(fmt::format("{}: the mesh has no triangles", file.string()));
    if (reach) {
        double diag = 0;
        for (int a = 0; a < 3; ++a) diag += std::pow(double(reach->max[a]) - reach->min[a], 2);
        diag = std::sqrt(diag);
        for (std::size_t v = 0; v < m.vertices.size(); ++v) {
            const double d = distanceToBox(m.vertices[v], *reach);
            if (d > kAbsurdReach * diag)
                throw MeshError(fmt::format(
                    "{}: a vertex is at ({}, {}, {}) after the transform, {:.4g} m from the domain, more than {} x "
                    "its diagonal ({:.4g} m): a broken export, or a mesh in other units (check transform.scale)",
                    file.string(), m.vertices[v][0], m.vertices[v][1], m.vertices[v][2], d, kAbsurdReach, diag));
        }
    }
    // A negative determinant (an odd number of negative scales) mirrors the
    // mesh: keep the triangles counter-clockwise seen from outside.
    if (tf.scale[0] * tf.scale[1] * tf.scale[2] < 0)
        for (auto& t : m.triangles) std::swap(t[1], t[2]);
    out.report = cleanAndCheck(m);
    if (m.triangles.empty())
        throw MeshError(fmt::format("{}: all {} triangles have zero area", file.string(), raw));
    return out;
}
} // namespace

} // namespace sphfx
