/// @file image.h
/// @brief An 8-bit RGB image, PNG read/write (libpng), and a small bitmap
/// font for the captions previews carry (frame, time, colour-bar labels).
///
/// The font is 5 x 7 pixels per glyph, drawn at an integer scale: digits,
/// A-Z (lower case is drawn as upper case) and `. , : = / - + ( ) % _`;
/// anything else is drawn as `?`. It is written by hand because a caption
/// of a few words does not justify a font-rendering dependency.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace sphfx {

using Rgb = std::array<uint8_t, 3>;

struct Image {
    int width = 0, height = 0;
    std::vector<uint8_t> rgb;  ///< row-major from the top row, 3 bytes per pixel

    Image() = default;
    Image(int w, int h, Rgb fill = {0, 0, 0});
    Rgb at(int x, int y) const {
        const std::size_t i = 3 * (std::size_t(y) * std::size_t(width) + std::size_t(x));
        return {rgb[i], rgb[i + 1], rgb[i + 2]};
    }
    void set(int x, int y, Rgb c) {
        const std::size_t i = 3 * (std::size_t(y) * std::size_t(width) + std::size_t(x));
        rgb[i] = c[0];
        rgb[i + 1] = c[1];
        rgb[i + 2] = c[2];
    }
    bool inside(int x, int y) const { return x >= 0 && y >= 0 && x < width && y < height; }
};

/// Write atomically (atomic_file.h); IoError naming the file on failure.
void writePng(const std::filesystem::path& file, const Image& img);
/// Read an 8-bit RGB or RGBA PNG (alpha dropped); IoError naming the file.
Image readPng(const std::filesystem::path& file);

/// Draw `text` with its top-left corner at (x, y); each font pixel is a
/// scale x scale block. Returns the width drawn [pixels].
int drawText(Image& img, int x, int y, const std::string& text, int scale, Rgb color);
/// Width and height `drawText` would cover.
int textWidth(const std::string& text, int scale);
inline int textHeight(int scale) { return 7 * scale; }

/// A filled rectangle clipped to the image.
void fillRect(Image& img, int x0, int y0, int w, int h, Rgb color);
/// Reduce by an integer factor (box filter over factor x factor pixels).
Image downscale(const Image& img, int factor);
/// Copy `src` into `dst` with its top-left corner at (x, y), clipped.
void blit(Image& dst, const Image& src, int x, int y);

} // namespace sphfx
