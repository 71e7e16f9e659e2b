/// @file render.h
/// @brief A small z-buffered software rasteriser for previews: shaded
/// triangle meshes (the surface, colliders), particles as shaded spheres
/// coloured by speed, a checkered floor and the domain's edges, seen through
/// a pinhole camera.
///
/// Plain perspective projection: a point q in camera coordinates (x right,
/// y up, z along the view) lands at pixel (w/2 + f x/z, h/2 - f y/z) with
/// f = (h/2) / tan(fov/2); pixel centres are at integer + 1/2. Depth is
/// interpolated perspective-correctly (1/z linear on the screen). Triangles
/// are clipped against a near plane, never culled (open meshes show both
/// sides; normals are turned to face the viewer). Single-threaded and in
/// input order, so an image is the same for any thread count.
#pragma once

#include "image.h"
#include "mesh.h"
#include "particles.h"

#include <array>
#include <vector>

namespace sphfx {

using Vec3f = std::array<float, 3>;

struct Camera {
    Vec3f eye{0, 0, 1}, target{0, 0, 0}, up{0, 1, 0};
    float fovDegrees = 40;  ///< vertical field of view
};

/// A camera on `target` (default: the box's centre) from 25 degrees of
/// azimuth and 20 of elevation, pulled back until all eight corners of the
/// box lie within 92 % of the frame of the given aspect (width / height).
Camera frameBox(const Box3& box, const Vec3f& up, float fovDegrees, double aspect, const Vec3f* target = nullptr);

/// Colour ramp for 0 <= t <= 1 (clamped): blue, cyan, yellow, red.
Rgb rampColour(float t);

class Rasterizer {
public:
    Rasterizer(int width, int height, const Camera& cam);

    /// Pixel coordinates and depth of a world point; false behind the near plane.
    bool project(const Vec3f& p, float& sx, float& sy, float& depth) const;
    /// Vertical gradient, top to bottom.
    void background(Rgb top, Rgb bottom);
    /// Smooth-shaded mesh (per-vertex normals; face normals if it has none).
    void drawMesh(const TriangleMesh& m, Rgb base, float specular);
    /// A checkered quad over the box's face lowest along `up`, checks of
    /// `check` metres (pick with niceCheckSize).
    void drawFloor(const Box3& box, const Vec3f& up, float check);
    /// Spheres of `radius` at the particles' positions, one colour each.
    void drawSpheres(const ParticleFrame& p, const std::vector<Rgb>& colours, float radius);
    /// The box's twelve edges (depth-tested, not written to the depth buffer).
    void drawBoxEdges(const Box3& box, Rgb colour);
    void drawLine(const Vec3f& a, const Vec3f& b, Rgb colour);

    const Image& image() const { return img_; }
    Image& image() { return img_; }
    /// Depth at a pixel (+inf where nothing was drawn).
    float depthAt(int x, int y) const { return depth_[std::size_t(y) * std::size_t(img_.width) + std::size_t(x)]; }
    float focalPixels() const { return focal_; }

private:
    template <class Shade>
    void rasterTriangle(const Vec3f (&world)[3], Shade&& shade);
    Vec3f toCamera(const Vec3f& p) const;
    Vec3f rayDirection(float px, float py) const;

    Image img_;
    std::vector<float> depth_;
    Camera cam_;
    Vec3f right_{}, up_{}, forward_{}, light_{};
    float focal_ = 1, near_ = 1e-4f;
};

/// 1, 2 or 5 times a power of ten, about a tenth of `extent`.
float niceCheckSize(float extent);

} // namespace sphfx
