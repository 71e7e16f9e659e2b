// An exact signed distance to an axis-aligned box (the rest frame of a test
// collider): shared by the scene and extremes tests.
#pragma once

#include "scene.h"

#include <algorithm>
#include <cmath>

namespace sphfx::test {

class BoxField final : public ShapeField {
public:
    BoxField(std::array<float, 3> centre, std::array<float, 3> half) : c_(centre), h_(half) {}
    static std::shared_ptr<BoxField> fromBounds(const Box3& b) {
        std::array<float, 3> c, h;
        for (int a = 0; a < 3; ++a) c[a] = 0.5f * (b.min[a] + b.max[a]), h[a] = 0.5f * (b.max[a] - b.min[a]);
        return std::make_shared<BoxField>(c, h);
    }
    struct Q final : ShapeQuery {
        std::array<float, 3> c, h;
        float distance(const float p[3]) override {
            float out = 0, in = -1e30f;
            for (int a = 0; a < 3; ++a) {
                const float q = std::fabs(p[a] - c[a]) - h[a];
                out += std::max(q, 0.f) * std::max(q, 0.f);
                in = std::max(in, q);
            }
            return std::sqrt(out) + std::min(in, 0.f);
        }
        void normal(const float p[3], float n[3]) override {
            const float e = 1e-5f;
            for (int a = 0; a < 3; ++a) {
                float lo[3] = {p[0], p[1], p[2]}, hi[3] = {p[0], p[1], p[2]};
                lo[a] -= e;
                hi[a] += e;
                n[a] = distance(hi) - distance(lo);
            }
            const float l = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
            for (int a = 0; a < 3; ++a) n[a] = l > 0 ? n[a] / l : 0.f;
        }
    };
    std::unique_ptr<ShapeQuery> query() const override {
        auto q = std::make_unique<Q>();
        q->c = c_;
        q->h = h_;
        return q;
    }
    Box3 bounds() const override {
        Box3 b;
        for (int a = 0; a < 3; ++a) b.min[a] = c_[a] - h_[a], b.max[a] = c_[a] + h_[a];
        return b;
    }
    float band() const override { return 1e30f; }

private:
    std::array<float, 3> c_, h_;
};

/// A solid box with an open-topped cavity (a tank): max(d_outer, -d_cavity),
/// the outer box `wall` thicker than the cavity all round, the cavity
/// reaching above the rim.
class TankField final : public ShapeField {
public:
    TankField(const Box3& cavity, float wall) {
        Box3 outer = cavity, hole = cavity;
        for (int a = 0; a < 3; ++a) outer.min[a] -= wall, outer.max[a] += wall;
        hole.max[1] += 2 * wall;
        outer_ = BoxField::fromBounds(outer);
        hole_ = BoxField::fromBounds(hole);
    }
    struct Q final : ShapeQuery {
        std::unique_ptr<ShapeQuery> o, h;
        float distance(const float p[3]) override { return std::max(o->distance(p), -h->distance(p)); }
        void normal(const float p[3], float n[3]) override {
            if (o->distance(p) >= -h->distance(p)) return o->normal(p, n);
            h->normal(p, n);
            for (int a = 0; a < 3; ++a) n[a] = -n[a];
        }
    };
    std::unique_ptr<ShapeQuery> query() const override {
        auto q = std::make_unique<Q>();
        q->o = outer_->query();
        q->h = hole_->query();
        return q;
    }
    Box3 bounds() const override { return outer_->bounds(); }
    float band() const override { return 1e30f; }

private:
    std::shared_ptr<BoxField> outer_, hole_;
};

} // namespace sphfx::test
