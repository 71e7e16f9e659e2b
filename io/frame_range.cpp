#include "frame_range.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <fmt/format.h>
#include <stdexcept>

namespace sphfx {

namespace {
int parseInt(const std::string& s, const std::string& whole) {
    int v = 0;
    const char* b = s.data();
    const char* e = s.data() + s.size();
    if (s.empty()) throw std::invalid_argument("empty frame number in '" + whole + "'");
    auto [ptr, ec] = std::from_chars(b, e, v);
    if (ec != std::errc() || ptr != e)
        throw std::invalid_argument("'" + s + "' is not a frame number in '" + whole + "'");
    return v;
}
std::string trim(std::string s) {
    while (!s.empty() && std::isspace((unsigned char)s.back())) s.pop_back();
    std::size_t i = 0;
    while (i < s.size() && std::isspace((unsigned char)s[i])) ++i;
    return s.substr(i);
}
} // namespace

std::vector<int> parseFrameRange(const std::string& text) {
    std::vector<int> out;
    const std::string whole = trim(text);
    if (whole.empty()) throw std::invalid_argument("empty frame range");
    std::size_t start = 0;
    while (start <= whole.size()) {
        std::size_t comma = whole.find(',', start);
        if (comma == std::string::npos) comma = whole.size();
        const std::string part = trim(whole.substr(start, comma - start));
        if (part.empty()) throw std::invalid_argument("empty item in frame list '" + whole + "'");
        // A leading '-' belongs to a negative first frame.
        const std::size_t dash = part.find('-', 1);
        if (dash == std::string::npos) {
            out.push_back(parseInt(part, whole));
        } else {
            const int a = parseInt(trim(part.substr(0, dash)), whole);
            std::string rest = trim(part.substr(dash + 1));
            int step = 1;
            const std::size_t x = rest.find_first_of("xX:");
            if (x != std::string::npos) {
                step = parseInt(trim(rest.substr(x + 1)), whole);
                rest = trim(rest.substr(0, x));
                if (step < 1) throw std::invalid_argument("frame step must be >= 1 in '" + part + "'");
            }
            const int b = parseInt(rest, whole);
            if (b < a) throw std::invalid_argument("frame range '" + part + "' ends before it starts");
            for (long f = a; f <= b; f += step) out.push_back(int(f));
        }
        start = comma + 1;
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

std::string formatFrameList(const std::vector<int>& f) {
    std::string s;
    std::size_t i = 0;
    while (i < f.size()) {
        std::size_t j = i;
        while (j + 1 < f.size() && f[j + 1] == f[j] + 1) ++j;
        if (!s.empty()) s += ',';
        s += (j > i) ? fmt::format("{}-{}", f[i], f[j]) : fmt::format("{}", f[i]);
        i = j + 1;
    }
    return s;
}

bool hasFrameToken(const std::string& p) {
    return p.find("$F") != std::string::npos || p.find('#') != std::string::npos;
}

std::string expandFramePattern(const std::string& p, int frame) {
    std::string out;
    for (std::size_t i = 0; i < p.size();) {
        if (p.compare(i, 2, "$F") == 0) {
            std::size_t j = i + 2;
            int pad = 0;
            while (j < p.size() && std::isdigit((unsigned char)p[j])) pad = pad * 10 + (p[j++] - '0');
            out += pad > 0 ? fmt::format("{:0{}d}", frame, pad) : fmt::format("{}", frame);
            i = j;
        } else if (p[i] == '#') {
            std::size_t j = i;
            while (j < p.size() && p[j] == '#') ++j;
            out += fmt::format("{:0{}d}", frame, int(j - i));
            i = j;
        } else {
            out += p[i++];
        }
    }
    return out;
}

} // namespace sphfx
