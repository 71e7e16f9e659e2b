// The only translation unit of the program that includes CGAL.
#include "mesh_import.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/clip.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/orientation.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/triangulate_faces.h>
#include <CGAL/Surface_mesh.h>

#include <cmath>
#include <map>

namespace sphfx {

namespace {
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Mesh = CGAL::Surface_mesh<K::Point_3>;
namespace PMP = CGAL::Polygon_mesh_processing;
} // namespace

namespace {
Mesh toSurfaceMesh(const TriangleMesh& mesh) {
    Mesh sm;
    std::vector<Mesh::Vertex_index> vs;
    vs.reserve(mesh.vertices.size());
    for (const auto& v : mesh.vertices) vs.push_back(sm.add_vertex(K::Point_3(v[0], v[1], v[2])));
    for (const auto& t : mesh.triangles) sm.add_face(vs[t[0]], vs[t[1]], vs[t[2]]);
    return sm;
}

TriangleMesh fromSurfaceMesh(const Mesh& sm) {
    TriangleMesh mesh;
    std::map<Mesh::Vertex_index, uint32_t> idx;
    for (auto v : sm.vertices()) {
        const auto& p = sm.point(v);
        idx[v] = uint32_t(mesh.vertices.size());
        mesh.vertices.push_back({float(p.x()), float(p.y()), float(p.z())});
    }
    for (auto f : sm.faces()) {
        std::array<uint32_t, 3> t;
        int k = 0;
        for (auto v : CGAL::vertices_around_face(sm.halfedge(f), sm)) t[k++] = idx[v];
        mesh.triangles.push_back(t);
    }
    return mesh;
}
} // namespace

TriangleMesh clipMeshToBox(const TriangleMesh& mesh, const Box3& box, bool closed) {
    Mesh sm = toSurfaceMesh(mesh);
    const K::Iso_cuboid_3 cuboid(K::Point_3(box.min[0], box.min[1], box.min[2]),
                                 K::Point_3(box.max[0], box.max[1], box.max[2]));
    PMP::clip(sm, cuboid, CGAL::parameters::clip_volume(closed));
    // clipping can cut a face into a polygon: keep triangles only
    if (!CGAL::is_triangle_mesh(sm)) PMP::triangulate_faces(sm);
    sm.collect_garbage();
    return fromSurfaceMesh(sm);
}

void checkWithCgal(TriangleMesh& mesh, MeshReport& r) {
    // Non-manifold edges (three or more faces) would be split by the soup
    // orientation below; count them on the soup first.
    std::map<std::pair<uint32_t, uint32_t>, int> edgeFaces;
    for (const auto& t : mesh.triangles)
        for (int k = 0; k < 3; ++k) {
            uint32_t a = t[k], b = t[(k + 1) % 3];
            if (a > b) std::swap(a, b);
            ++edgeFaces[{a, b}];
        }
    r.nonManifoldEdges = 0;
    for (const auto& [e, n] : edgeFaces) r.nonManifoldEdges += n > 2 ? 1 : 0;

    std::vector<K::Point_3> points;
    points.reserve(mesh.vertices.size());
    for (const auto& v : mesh.vertices) points.emplace_back(v[0], v[1], v[2]);
    std::vector<std::vector<std::size_t>> polygons;
    polygons.reserve(mesh.triangles.size());
    for (const auto& t : mesh.triangles) polygons.push_back({t[0], t[1], t[2]});
    PMP::orient_polygon_soup(points, polygons);  // consistent orientation (splits non-manifold vertices)
    Mesh sm;
    PMP::polygon_soup_to_polygon_mesh(points, polygons, sm);
    r.boundaryEdges = 0;
    for (auto h : sm.halfedges()) r.boundaryEdges += sm.is_border(h) ? 1 : 0;
    r.closed = r.boundaryEdges == 0 && r.nonManifoldEdges == 0 && CGAL::is_closed(sm);
    if (!r.closed) return;
    if (!PMP::is_outward_oriented(sm)) {
        PMP::reverse_face_orientations(sm);
        r.reversed = true;
    }
    r.volume = CGAL::to_double(PMP::volume(sm));
    mesh = fromSurfaceMesh(sm);  // the (possibly re-oriented) triangles
    r.vertices = mesh.vertices.size();
    r.triangles = mesh.triangles.size();
}

} // namespace sphfx
