/// @file kernels.h
/// @brief The three smoothing kernels of Müller, Charypar & Gross 2003 (as used
/// in the seed paper, section 3.5): poly6 for density, the spiky kernel's
/// gradient for pressure, and the viscosity kernel's Laplacian for viscosity.
/// All take the kernel (support) radius h in metres and vanish for r >= h.
#pragma once

#include <cmath>
#include <numbers>

namespace sphfx {

struct SphKernels {
    float h = 1, h2 = 1;
    float poly6Coef = 0;     ///< 315 / (64 pi h^9)
    float spikyCoef = 0;     ///< 15 / (pi h^6)          (W_spiky)
    float spikyGradCoef = 0; ///< 45 / (pi h^6)          (|grad W_spiky| = c (h-r)^2)
    float viscCoef = 0;      ///< 15 / (2 pi h^3)        (W_viscosity)
    float viscLapCoef = 0;   ///< 45 / (pi h^6)          (lap W_viscosity = c (h-r))

    explicit SphKernels(double hMeters) { setRadius(hMeters); }

    void setRadius(double hm) {
        const double pi = std::numbers::pi;
        h = float(hm);
        h2 = float(hm * hm);
        poly6Coef = float(315.0 / (64.0 * pi * std::pow(hm, 9)));
        spikyCoef = float(15.0 / (pi * std::pow(hm, 6)));
        spikyGradCoef = float(45.0 / (pi * std::pow(hm, 6)));
        viscCoef = float(15.0 / (2.0 * pi * std::pow(hm, 3)));
        viscLapCoef = float(45.0 / (pi * std::pow(hm, 6)));
    }

    /// W_poly6 from the squared distance (no square root needed).
    float poly6(float r2) const {
        if (r2 >= h2) return 0.f;
        const float t = h2 - r2;
        return poly6Coef * t * t * t;
    }
    /// d W_poly6 / dr (scalar; the gradient is this times r_vec / r).
    float poly6Derivative(float r) const {
        if (r >= h) return 0.f;
        const float t = h2 - r * r;
        return -6.f * poly6Coef * r * t * t;
    }
    float spiky(float r) const {
        if (r >= h) return 0.f;
        const float t = h - r;
        return spikyCoef * t * t * t;
    }
    /// d W_spiky / dr = -45/(pi h^6) (h - r)^2 (negative: points inwards).
    float spikyDerivative(float r) const {
        if (r >= h) return 0.f;
        const float t = h - r;
        return -spikyGradCoef * t * t;
    }
    float viscosity(float r) const {
        if (r >= h || r <= 0.f) return 0.f;
        const float q = r / h;
        return viscCoef * (-0.5f * q * q * q + q * q + 0.5f / q - 1.f);
    }
    /// Laplacian of W_viscosity: 45/(pi h^6) (h - r), positive on [0, h).
    float viscosityLaplacian(float r) const {
        if (r >= h) return 0.f;
        return viscLapCoef * (h - r);
    }
};

/// The cubic B-spline kernel (Monaghan 1992) with support h, the kernel of
/// the DFSPH literature and of SPlisHSPlasH: one kernel for W and grad W, as
/// DFSPH's linearised density needs (poly6's gradient vanishes at r -> 0,
/// which lets particles pair up under pressure).
///   W(q) = s (6 q^3 - 6 q^2 + 1) for q <= 1/2, s 2 (1 - q)^3 for q <= 1,
///   q = r / h, s = 8 / (pi h^3).
struct CubicKernel {
    float h = 1, h2 = 1, invH = 1;
    float coef = 0;      ///< 8 / (pi h^3)
    float gradCoef = 0;  ///< 6 * 8 / (pi h^4)

    explicit CubicKernel(double hMeters) {
        const double pi = std::numbers::pi;
        h = float(hMeters);
        h2 = float(hMeters * hMeters);
        invH = float(1.0 / hMeters);
        coef = float(8.0 / (pi * hMeters * hMeters * hMeters));
        gradCoef = float(48.0 / (pi * std::pow(hMeters, 4)));
    }
    /// Both pieces evaluated and one selected (no branch: q <= 1/2 is
    /// taken by an eighth of the neighbours in no pattern a predictor sees).
    float W(float r) const {
        const float q = r * invH, t = 1.f - q;
        const float inner = coef * (6.f * q * q * (q - 1.f) + 1.f), outer = coef * 2.f * t * t * t;
        const float w = q <= 0.5f ? inner : outer;
        return q >= 1.f ? 0.f : w;
    }
    /// dW/dr divided by r (the gradient is this times the vector r_ij); 0 at r = 0.
    float dWdrOverR(float r) const {
        const float q = r * invH;
        const float d = q <= 0.5f ? q * (3.f * q - 2.f) : -(1.f - q) * (1.f - q);
        const float g = gradCoef * d / r;
        return q >= 1.f || r <= 0.f ? 0.f : g;
    }
};

} // namespace sphfx
