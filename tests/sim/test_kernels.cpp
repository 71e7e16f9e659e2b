// Kernels of Müller et al. 2003: normalisation, derivatives, sign of the
// viscosity Laplacian, and the lattice mass calibration.
#include "kernels.h"
#include "solver.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

using namespace sphfx;

namespace {
// Integral of a radial function over a cell-centred cubic lattice covering
// [-h, h]^3 (cell centres never hit r = 0, where W_viscosity is singular).
double latticeIntegral(double h, int cellsPerH, const std::function<double(double)>& W) {
    const double d = h / cellsPerH;
    double sum = 0;
    for (int i = -cellsPerH; i < cellsPerH; ++i)
        for (int j = -cellsPerH; j < cellsPerH; ++j)
            for (int k = -cellsPerH; k < cellsPerH; ++k) {
                const double x = (i + 0.5) * d, y = (j + 0.5) * d, z = (k + 0.5) * d;
                sum += W(std::sqrt(x * x + y * y + z * z));
            }
    return sum * d * d * d;
}
} // namespace

TEST(Kernels, EachIntegratesToOne) {
    for (double h : {0.01, 1.0, 3.0}) {
        const SphKernels k(h);
        EXPECT_NEAR(latticeIntegral(h, 60, [&](double r) { return k.poly6(float(r * r)); }), 1.0, 2e-3) << h;
        EXPECT_NEAR(latticeIntegral(h, 60, [&](double r) { return k.spiky(float(r)); }), 1.0, 2e-3) << h;
        EXPECT_NEAR(latticeIntegral(h, 60, [&](double r) { return k.viscosity(float(r)); }), 1.0, 1e-2) << h;
    }
}

TEST(Kernels, VanishAtAndBeyondSupport) {
    const SphKernels k(0.5);
    for (float r : {0.5f, 0.6f, 2.f}) {
        EXPECT_EQ(k.poly6(r * r), 0.f);
        EXPECT_EQ(k.spiky(r), 0.f);
        EXPECT_EQ(k.spikyDerivative(r), 0.f);
        EXPECT_EQ(k.viscosity(r), 0.f);
        EXPECT_EQ(k.viscosityLaplacian(r), 0.f);
    }
}

TEST(Kernels, DerivativesMatchFiniteDifferences) {
    const double h = 1.0;
    const SphKernels k(h);
    for (double r = 0.05; r < 0.95; r += 0.05) {
        const double e = 1e-3;
        const double fdPoly = (k.poly6(float((r + e) * (r + e))) - k.poly6(float((r - e) * (r - e)))) / (2 * e);
        EXPECT_NEAR(k.poly6Derivative(float(r)), fdPoly, 2e-3 * std::max(1.0, std::fabs(fdPoly))) << r;
        const double fdSpiky = (k.spiky(float(r + e)) - k.spiky(float(r - e))) / (2 * e);
        EXPECT_NEAR(k.spikyDerivative(float(r)), fdSpiky, 2e-3 * std::max(1.0, std::fabs(fdSpiky))) << r;
    }
    // Laplacian of a radial function, W'' + 2 W'/r, by finite differences of
    // W_viscosity (float): from r = h/4, where the 1/r term's higher
    // derivatives keep the truncation error of the stencil under 1%.
    for (double r = 0.25; r < 0.95; r += 0.05) {
        const double e = 2e-3;
        auto W = [&](double x) { return double(k.viscosity(float(x))); };
        const double d1 = (W(r + e) - W(r - e)) / (2 * e);
        const double d2 = (W(r + e) - 2 * W(r) + W(r - e)) / (e * e);
        // float rounding in W makes the stencil's error absolute: compare to
        // 2% of the Laplacian's peak value, lap W(0) = 45/(pi h^5)
        EXPECT_NEAR(k.viscosityLaplacian(float(r)), d2 + 2 * d1 / r, 2e-2 * k.viscosityLaplacian(0.f)) << r;
    }
}

TEST(Kernels, ViscosityLaplacianPositiveInside) {
    const SphKernels k(0.02);
    for (int i = 0; i < 1000; ++i) {
        const float r = 0.02f * float(i) / 1000.f;
        EXPECT_GT(k.viscosityLaplacian(r), 0.f) << r;
    }
}

TEST(Kernels, LatticeMassGivesRestDensityInFullLattice) {
    for (float ratio : {1.5f, 2.f, 3.f}) {
        const float s = 0.01f, h = ratio * s, rho0 = 1000.f;
        const float m = latticeParticleMass(rho0, s, h);
        const SphKernels k(h);
        double rho = 0;
        for (int a = -4; a <= 4; ++a)
            for (int b = -4; b <= 4; ++b)
                for (int c = -4; c <= 4; ++c) rho += m * k.poly6(s * s * float(a * a + b * b + c * c));
        EXPECT_NEAR(rho, rho0, 1e-3 * rho0) << ratio;
        // and the mass is close to rho0 s^3 (the lattice sum is ~ the integral)
        EXPECT_NEAR(m, rho0 * s * s * s, 0.1 * rho0 * s * s * s) << ratio;
    }
}
