// The preview rasteriser and images: projection against the pinhole
// formula, depth order, framing, PNG round trip, captions.
#include "errors.h"
#include "image.h"
#include "render.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>

#include <unistd.h>

using namespace sphfx;
namespace fs = std::filesystem;

namespace {

/// A UV sphere: `rings` x `segments` quads split in two, outward normals.
TriangleMesh uvSphere(float radius, const Vec3f& c, int rings, int segments) {
    TriangleMesh m;
    for (int i = 0; i <= rings; ++i) {
        const double th = M_PI * i / rings;
        for (int j = 0; j < segments; ++j) {
            const double ph = 2 * M_PI * j / segments;
            const std::array<float, 3> n{float(std::sin(th) * std::cos(ph)), float(std::cos(th)),
                                         float(std::sin(th) * std::sin(ph))};
            m.normals.push_back(n);
            m.vertices.push_back({c[0] + radius * n[0], c[1] + radius * n[1], c[2] + radius * n[2]});
        }
    }
    auto at = [&](int i, int j) { return uint32_t(i * segments + (j % segments)); };
    for (int i = 0; i < rings; ++i)
        for (int j = 0; j < segments; ++j) {
            m.triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
            m.triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
        }
    return m;
}

std::size_t covered(const Rasterizer& r) {
    std::size_t n = 0;
    for (int y = 0; y < r.image().height; ++y)
        for (int x = 0; x < r.image().width; ++x) n += std::isfinite(r.depthAt(x, y));
    return n;
}

Camera onAxis(float distance, float fov) {
    Camera c;
    c.eye = {0, 0, distance};
    c.target = {0, 0, 0};
    c.fovDegrees = fov;
    return c;
}

} // namespace

TEST(Render, SphereSilhouetteHasTheRadiusThePinholeGives) {
    // A sphere of radius R seen from distance D subtends a cone of half-angle
    // asin(R/D): its outline is a circle of radius f tan(asin(R/D)) pixels.
    for (const float D : {3.f, 1.5f}) {
        Rasterizer r(400, 400, onAxis(D, 40));
        const float R = 0.5f;
        r.drawMesh(uvSphere(R, {0, 0, 0}, 96, 192), {200, 200, 200}, 0.f);
        const double expected = r.focalPixels() * std::tan(std::asin(R / D));
        const double measured = std::sqrt(double(covered(r)) / M_PI);
        EXPECT_NEAR(measured, expected, 0.01 * expected) << "distance " << D;
        EXPECT_GT(expected, 30);  // large enough for a 1 % test to mean something
    }
}

TEST(Render, ParticleSpheresCoverTheirProjectedDisc) {
    ParticleFrame p;
    p.resize(1);
    p.px[0] = p.py[0] = p.pz[0] = 0;
    Rasterizer r(300, 300, onAxis(2, 30));
    const float radius = 0.1f;
    r.drawSpheres(p, {Rgb{255, 0, 0}}, radius);
    const double rp = r.focalPixels() * radius / 2;
    EXPECT_NEAR(double(covered(r)), M_PI * rp * rp, 0.04 * M_PI * rp * rp);
    // the front of the sphere is nearer than its centre by the radius
    EXPECT_NEAR(r.depthAt(150, 150), 2 - radius, 1e-3);
}

TEST(Render, TheNearerSurfaceWinsWhateverTheDrawingOrder) {
    const TriangleMesh nearer = uvSphere(0.3f, {0.1f, 0, 0.5f}, 24, 48), farther = uvSphere(0.5f, {0, 0, 0}, 24, 48);
    Rasterizer a(200, 150, onAxis(3, 40)), b(200, 150, onAxis(3, 40));
    a.drawMesh(nearer, {255, 0, 0}, 0.f);
    a.drawMesh(farther, {0, 0, 255}, 0.f);
    b.drawMesh(farther, {0, 0, 255}, 0.f);
    b.drawMesh(nearer, {255, 0, 0}, 0.f);
    EXPECT_EQ(a.image().rgb, b.image().rgb);
    const Rgb centre = a.image().at(100 + int(std::lround(a.focalPixels() * 0.1 / 2.5)), 75);
    EXPECT_GT(centre[0], centre[2]) << "the red sphere is in front";
}

TEST(Render, TrianglesCrossingTheCameraPlaneAreClippedNotLost) {
    // A floor under a camera standing on it: half the floor is behind the
    // camera. The half in front must still cover the lower half of the image.
    Camera c;
    c.eye = {0, 0.5f, 0};
    c.target = {0, 0.5f, -1};
    c.fovDegrees = 60;
    Rasterizer r(200, 100, c);
    r.drawFloor(Box3{{-50, 0, -50}, {50, 1, 50}}, {0, 1, 0}, 1.f);
    for (int x = 0; x < 200; x += 20) EXPECT_TRUE(std::isfinite(r.depthAt(x, 95))) << x;
    for (int x = 0; x < 200; x += 20) EXPECT_FALSE(std::isfinite(r.depthAt(x, 20))) << x;
}

TEST(Render, TheDefaultCameraFitsTheWholeDomainTightly) {
    const Box3 boxes[] = {{{0, 0, 0}, {0.6f, 0.4f, 0.021f}}, {{0, 0, 0}, {1, 1, 1}}, {{-5, 0, -1}, {5, 2, 1}},
                          {{0, 0, 0}, {0.02f, 3, 0.02f}}};
    for (const Box3& b : boxes)
        for (const double aspect : {16.0 / 9.0, 1.0, 0.5}) {
            const int h = 400, w = int(h * aspect);
            const Camera c = frameBox(b, {0, 1, 0}, 40, aspect);
            Rasterizer r(w, h, c);
            double margin = 1e30;
            for (int k = 0; k < 8; ++k) {
                const Vec3f p{(k & 1) ? b.max[0] : b.min[0], (k & 2) ? b.max[1] : b.min[1], (k & 4) ? b.max[2] : b.min[2]};
                float sx, sy, z;
                ASSERT_TRUE(r.project(p, sx, sy, z));
                EXPECT_GE(sx, 0);
                EXPECT_LE(sx, w);
                EXPECT_GE(sy, 0);
                EXPECT_LE(sy, h);
                margin = std::min({margin, double(sx) / w, double(w - sx) / w, double(sy) / h, double(h - sy) / h});
            }
            EXPECT_LT(margin, 0.06) << "the domain fills the frame (closest corner to an edge)";
        }
}

TEST(Image, PngRoundTripIsExactAndABadFileNamesItself) {
    Image img(37, 21, {10, 20, 30});
    for (int x = 0; x < 37; ++x) img.set(x, x % 21, {uint8_t(7 * x), 255, uint8_t(255 - x)});
    drawText(img, 2, 2, "T 0.5 S", 1, {255, 255, 0});
    const fs::path f = fs::temp_directory_path() / ("sphfx_png_" + std::to_string(::getpid()) + ".png");
    writePng(f, img);
    const Image back = readPng(f);
    EXPECT_EQ(back.width, 37);
    EXPECT_EQ(back.height, 21);
    EXPECT_EQ(back.rgb, img.rgb);
    std::ofstream(f) << "not a png";
    try {
        readPng(f);
        ADD_FAILURE() << "read a text file as PNG";
    } catch (const IoError& e) {
        EXPECT_NE(std::string(e.what()).find(f.string()), std::string::npos) << e.what();
    }
    fs::remove(f);
}

TEST(Image, TextStaysInsideTheBoxItReports) {
    for (const int scale : {1, 3}) {
        Image img(500, 60, {0, 0, 0});
        const std::string text = "FRAME 0012 t=1.5 (50%) M";  // M and F reach both edges of their cells
        const int w = drawText(img, 5, 7, text, scale, {255, 255, 255});
        EXPECT_EQ(w, textWidth(text, scale));
        int x0 = 1 << 30, x1 = -1, y0 = 1 << 30, y1 = -1;
        for (int y = 0; y < img.height; ++y)
            for (int x = 0; x < img.width; ++x)
                if (img.at(x, y)[0]) {
                    x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
                }
        EXPECT_EQ(x0, 5);
        EXPECT_EQ(x1, 5 + w - 1);
        EXPECT_EQ(y0, 7);
        EXPECT_EQ(y1, 7 + textHeight(scale) - 1);
    }
}

TEST(Image, DownscaleAveragesBlocks) {
    Image img(4, 2, {0, 0, 0});
    img.set(0, 0, {200, 100, 40});
    img.set(1, 1, {200, 100, 40});
    const Image s = downscale(img, 2);
    ASSERT_EQ(s.width, 2);
    EXPECT_EQ(s.at(0, 0), (Rgb{100, 50, 20}));
    EXPECT_EQ(s.at(1, 0), (Rgb{0, 0, 0}));
}
