#include "render.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sphfx {

namespace {

Vec3f add(const Vec3f& a, const Vec3f& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3f sub(const Vec3f& a, const Vec3f& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3f mul(const Vec3f& a, float s) { return {a[0] * s, a[1] * s, a[2] * s}; }
float dot(const Vec3f& a, const Vec3f& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3f cross(const Vec3f& a, const Vec3f& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3f normalized(const Vec3f& a) {
    const float l = std::sqrt(dot(a, a));
    return l > 0 ? mul(a, 1.f / l) : a;
}
uint8_t toByte(float v) { return uint8_t(std::lround(std::clamp(v, 0.f, 255.f))); }
Rgb mix(Rgb a, Rgb b, float t) {
    return {toByte(a[0] + (b[0] - a[0]) * t), toByte(a[1] + (b[1] - a[1]) * t), toByte(a[2] + (b[2] - a[2]) * t)};
}
Rgb scaled(Rgb c, float s, float add = 0) {
    return {toByte(c[0] * s + add), toByte(c[1] * s + add), toByte(c[2] * s + add)};
}

/// An orthonormal pair perpendicular to `up`: "front" (towards +z where it can) and "side".
void frameAround(const Vec3f& up, Vec3f& front, Vec3f& side) {
    Vec3f ref{0, 0, 1};
    if (std::fabs(dot(ref, up)) > 0.9f) ref = {1, 0, 0};
    front = normalized(sub(ref, mul(up, dot(ref, up))));
    side = cross(up, front);
}

} // namespace

Camera frameBox(const Box3& box, const Vec3f& upIn, float fovDegrees, double aspect, const Vec3f* target) {
    Camera c;
    c.up = normalized(upIn);
    c.fovDegrees = fovDegrees;
    c.target = target ? *target
                      : Vec3f{0.5f * (box.min[0] + box.max[0]), 0.5f * (box.min[1] + box.max[1]),
                              0.5f * (box.min[2] + box.max[2])};
    Vec3f front, side;
    frameAround(c.up, front, side);
    const float az = 25.f * float(M_PI) / 180.f, el = 20.f * float(M_PI) / 180.f;
    const Vec3f back = normalized(add(mul(add(mul(front, std::cos(az)), mul(side, std::sin(az))), std::cos(el)),
                                      mul(c.up, std::sin(el))));
    const Vec3f f = mul(back, -1.f), r = normalized(cross(f, c.up)), u = cross(r, f);
    const double tanV = std::tan(0.5 * fovDegrees * M_PI / 180.0) * 0.92, tanH = tanV * aspect;
    double d = 0;
    for (int k = 0; k < 8; ++k) {
        const Vec3f corner{(k & 1) ? box.max[0] : box.min[0], (k & 2) ? box.max[1] : box.min[1],
                           (k & 4) ? box.max[2] : box.min[2]};
        const Vec3f q = sub(corner, c.target);
        const double along = dot(q, back);
        d = std::max({d, std::fabs(dot(q, r)) / tanH + along, std::fabs(dot(q, u)) / tanV + along, along * 1.01});
    }
    if (d <= 0) d = 1;
    c.eye = add(c.target, mul(back, float(d)));
    return c;
}

Rgb rampColour(float t) {
    static const Rgb stops[] = {{30, 60, 160}, {40, 170, 230}, {250, 210, 60}, {220, 40, 30}};
    t = std::clamp(std::isfinite(t) ? t : 1.f, 0.f, 1.f) * 3.f;
    const int i = std::min(2, int(t));
    return mix(stops[i], stops[i + 1], t - float(i));
}

float niceCheckSize(float extent) {
    if (!(extent > 0)) return 1.f;
    const double target = extent / 10.0, p = std::pow(10.0, std::floor(std::log10(target)));
    for (double m : {1.0, 2.0, 5.0, 10.0})
        if (m * p >= target * 0.7) return float(m * p);
    return float(10 * p);
}

Rasterizer::Rasterizer(int width, int height, const Camera& cam)
    : img_(width, height), depth_(std::size_t(width) * std::size_t(height), std::numeric_limits<float>::infinity()),
      cam_(cam) {
    forward_ = normalized(sub(cam.target, cam.eye));
    right_ = normalized(cross(forward_, normalized(cam.up)));
    if (dot(right_, right_) == 0) right_ = normalized(cross(forward_, Vec3f{1, 0, 0}));
    up_ = cross(right_, forward_);
    focal_ = float(0.5 * height / std::tan(0.5 * cam.fovDegrees * M_PI / 180.0));
    near_ = std::max(1e-6f, 1e-4f * std::sqrt(dot(sub(cam.target, cam.eye), sub(cam.target, cam.eye))));
    // The sun: above, a little to the right, from behind the camera.
    light_ = normalized(add(add(mul(normalized(cam.up), 0.8f), mul(forward_, -0.45f)), mul(right_, 0.35f)));
}

Vec3f Rasterizer::toCamera(const Vec3f& p) const {
    const Vec3f q = sub(p, cam_.eye);
    return {dot(q, right_), dot(q, up_), dot(q, forward_)};
}

Vec3f Rasterizer::rayDirection(float px, float py) const {
    const float x = (px - 0.5f * float(img_.width)) / focal_, y = (0.5f * float(img_.height) - py) / focal_;
    return normalized(add(add(forward_, mul(right_, x)), mul(up_, y)));
}

bool Rasterizer::project(const Vec3f& p, float& sx, float& sy, float& depth) const {
    const Vec3f c = toCamera(p);
    if (c[2] <= near_) return false;
    sx = 0.5f * float(img_.width) + focal_ * c[0] / c[2];
    sy = 0.5f * float(img_.height) - focal_ * c[1] / c[2];
    depth = c[2];
    return true;
}

void Rasterizer::background(Rgb top, Rgb bottom) {
    for (int y = 0; y < img_.height; ++y) {
        const Rgb c = mix(top, bottom, img_.height > 1 ? float(y) / float(img_.height - 1) : 0.f);
        for (int x = 0; x < img_.width; ++x) img_.set(x, y, c);
    }
}

// Clip the triangle (camera space) to z >= near, then rasterise the fan.
// shade(b, depth, px, py) returns the colour at a pixel that passed the
// depth test; b are the original triangle's barycentric weights.
template <class Shade>
void Rasterizer::rasterTriangle(const Vec3f (&world)[3], Shade&& shade) {
    struct V {
        Vec3f c;   // camera coordinates
        Vec3f b;   // weights of the original corners
    };
    V in[3];
    for (int k = 0; k < 3; ++k) {
        in[k].c = toCamera(world[k]);
        in[k].b = {k == 0 ? 1.f : 0.f, k == 1 ? 1.f : 0.f, k == 2 ? 1.f : 0.f};
    }
    V poly[4];
    int n = 0;
    for (int k = 0; k < 3; ++k) {
        const V& a = in[k];
        const V& b = in[(k + 1) % 3];
        const bool ina = a.c[2] > near_, inb = b.c[2] > near_;
        if (ina) poly[n++] = a;
        if (ina != inb) {
            const float t = (near_ - a.c[2]) / (b.c[2] - a.c[2]);
            poly[n++] = {add(a.c, mul(sub(b.c, a.c), t)), add(a.b, mul(sub(b.b, a.b), t))};
        }
    }
    if (n < 3) return;
    float sx[4], sy[4], iz[4];
    for (int k = 0; k < n; ++k) {
        iz[k] = 1.f / poly[k].c[2];
        sx[k] = 0.5f * float(img_.width) + focal_ * poly[k].c[0] * iz[k];
        sy[k] = 0.5f * float(img_.height) - focal_ * poly[k].c[1] * iz[k];
    }
    for (int t = 1; t + 1 < n; ++t) {
        const int i0 = 0, i1 = t, i2 = t + 1;
        const float area = (sx[i1] - sx[i0]) * (sy[i2] - sy[i0]) - (sx[i2] - sx[i0]) * (sy[i1] - sy[i0]);
        if (!(std::fabs(area) > 1e-12f)) continue;
        const int x0 = std::max(0, int(std::floor(std::min({sx[i0], sx[i1], sx[i2]}))));
        const int x1 = std::min(img_.width - 1, int(std::ceil(std::max({sx[i0], sx[i1], sx[i2]}))));
        const int y0 = std::max(0, int(std::floor(std::min({sy[i0], sy[i1], sy[i2]}))));
        const int y1 = std::min(img_.height - 1, int(std::ceil(std::max({sy[i0], sy[i1], sy[i2]}))));
        const float inv = 1.f / area;
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                const float px = float(x) + 0.5f, py = float(y) + 0.5f;
                const float l0 = ((sx[i1] - px) * (sy[i2] - py) - (sx[i2] - px) * (sy[i1] - py)) * inv;
                const float l1 = ((sx[i2] - px) * (sy[i0] - py) - (sx[i0] - px) * (sy[i2] - py)) * inv;
                const float l2 = 1.f - l0 - l1;
                if (l0 < 0 || l1 < 0 || l2 < 0) continue;
                const float w0 = l0 * iz[i0], w1 = l1 * iz[i1], w2 = l2 * iz[i2], wsum = w0 + w1 + w2;
                const float z = 1.f / wsum;
                float& zb = depth_[std::size_t(y) * std::size_t(img_.width) + std::size_t(x)];
                if (!(z < zb)) continue;
                const Vec3f b = mul(add(add(mul(poly[i0].b, w0), mul(poly[i1].b, w1)), mul(poly[i2].b, w2)), z);
                zb = z;
                img_.set(x, y, shade(b, px, py));
            }
    }
}

void Rasterizer::drawMesh(const TriangleMesh& m, Rgb base, float specular) {
    const bool smooth = m.normals.size() == m.vertices.size();
    const Rgb sky{200, 215, 235};
    for (const auto& t : m.triangles) {
        const Vec3f w[3] = {m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]};
        const Vec3f face = normalized(cross(sub(w[1], w[0]), sub(w[2], w[0])));
        rasterTriangle(w, [&](const Vec3f& b, float px, float py) {
            Vec3f n = face;
            if (smooth) {
                const Vec3f &n0 = m.normals[t[0]], &n1 = m.normals[t[1]], &n2 = m.normals[t[2]];
                n = normalized(add(add(mul(n0, b[0]), mul(n1, b[1])), mul(n2, b[2])));
            }
            const Vec3f view = mul(rayDirection(px, py), -1.f);
            float nv = dot(n, view);
            if (nv < 0) {
                n = mul(n, -1.f);
                nv = -nv;
            }
            const float diffuse = std::max(0.f, dot(n, light_));
            const Vec3f h = normalized(add(light_, view));
            const float spec = specular * std::pow(std::max(0.f, dot(n, h)), 48.f) * 255.f;
            const Rgb lit = scaled(base, 0.28f + 0.72f * diffuse, spec);
            const float rim = 1.f - nv;
            return mix(lit, sky, 0.35f * rim * rim * rim);
        });
    }
}

void Rasterizer::drawFloor(const Box3& box, const Vec3f& upIn, float check) {
    const Vec3f up = normalized(upIn);
    int axis = 0;
    for (int a = 1; a < 3; ++a)
        if (std::fabs(up[std::size_t(a)]) > std::fabs(up[std::size_t(axis)])) axis = a;
    const float level = up[std::size_t(axis)] >= 0 ? box.min[axis] : box.max[axis];
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    Vec3f c[4];
    for (int k = 0; k < 4; ++k) {
        c[k][std::size_t(axis)] = level;
        c[k][std::size_t(a1)] = (k == 1 || k == 2) ? box.max[a1] : box.min[a1];
        c[k][std::size_t(a2)] = (k >= 2) ? box.max[a2] : box.min[a2];
    }
    const Rgb light{205, 205, 200}, dark{175, 175, 172};
    for (const auto& tri : {std::array<int, 3>{0, 1, 2}, std::array<int, 3>{0, 2, 3}}) {
        const Vec3f w[3] = {c[tri[0]], c[tri[1]], c[tri[2]]};
        rasterTriangle(w, [&](const Vec3f& b, float, float) {
            const Vec3f p = add(add(mul(w[0], b[0]), mul(w[1], b[1])), mul(w[2], b[2]));
            const long i = long(std::floor((p[std::size_t(a1)] - box.min[a1]) / check));
            const long j = long(std::floor((p[std::size_t(a2)] - box.min[a2]) / check));
            return ((i + j) & 1) ? dark : light;
        });
    }
}

void Rasterizer::drawSpheres(const ParticleFrame& p, const std::vector<Rgb>& colours, float radius) {
    const Vec3f lc{dot(light_, right_), dot(light_, up_), -dot(light_, forward_)};  // towards the light, camera frame
    for (std::size_t i = 0; i < p.size(); ++i) {
        float sx, sy, z;
        if (!project({p.px[i], p.py[i], p.pz[i]}, sx, sy, z)) continue;
        const float rp = std::max(0.75f, focal_ * radius / z);
        const int x0 = std::max(0, int(std::floor(sx - rp))), x1 = std::min(img_.width - 1, int(std::ceil(sx + rp)));
        const int y0 = std::max(0, int(std::floor(sy - rp))), y1 = std::min(img_.height - 1, int(std::ceil(sy + rp)));
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                const float dx = (float(x) + 0.5f - sx) / rp, dy = (float(y) + 0.5f - sy) / rp;
                const float d2 = dx * dx + dy * dy;
                if (d2 > 1.f) continue;
                const float nz = std::sqrt(1.f - d2);
                const float depth = z - radius * nz;
                float& zb = depth_[std::size_t(y) * std::size_t(img_.width) + std::size_t(x)];
                if (!(depth < zb)) continue;
                zb = depth;
                const float diffuse = std::max(0.f, dx * lc[0] - dy * lc[1] + nz * lc[2]);
                img_.set(x, y, scaled(colours[i], 0.4f + 0.6f * diffuse));
            }
    }
}

void Rasterizer::drawLine(const Vec3f& a, const Vec3f& b, Rgb colour) {
    Vec3f ca = toCamera(a), cb = toCamera(b);
    if (ca[2] <= near_ && cb[2] <= near_) return;
    if (ca[2] <= near_) ca = add(ca, mul(sub(cb, ca), (near_ - ca[2]) / (cb[2] - ca[2])));
    if (cb[2] <= near_) cb = add(cb, mul(sub(ca, cb), (near_ - cb[2]) / (ca[2] - cb[2])));
    const float ax = 0.5f * float(img_.width) + focal_ * ca[0] / ca[2], ay = 0.5f * float(img_.height) - focal_ * ca[1] / ca[2];
    const float bx = 0.5f * float(img_.width) + focal_ * cb[0] / cb[2], by = 0.5f * float(img_.height) - focal_ * cb[1] / cb[2];
    const int steps = std::min(1 << 16, int(std::ceil(std::max(std::fabs(bx - ax), std::fabs(by - ay)))) + 1);
    for (int s = 0; s <= steps; ++s) {
        const float t = float(s) / float(steps);
        const int x = int(std::floor(ax + (bx - ax) * t)), y = int(std::floor(ay + (by - ay) * t));
        if (!img_.inside(x, y)) continue;
        const float z = 1.f / ((1.f - t) / ca[2] + t / cb[2]);
        if (z <= depthAt(x, y) * 1.002f) img_.set(x, y, colour);
    }
}

void Rasterizer::drawBoxEdges(const Box3& box, Rgb colour) {
    for (int k = 0; k < 8; ++k)
        for (int a = 0; a < 3; ++a) {
            if (k & (1 << a)) continue;
            const int j = k | (1 << a);
            auto corner = [&](int c) {
                return Vec3f{(c & 1) ? box.max[0] : box.min[0], (c & 2) ? box.max[1] : box.min[1],
                             (c & 4) ? box.max[2] : box.min[2]};
            };
            drawLine(corner(k), corner(j), colour);
        }
}

} // namespace sphfx
