#include "surface_io.h"

#include "atomic_file.h"
#include "errors.h"
#include "vdb_file.h"
#include "vdb_uuid.h"
#include "surfacer.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <cstdint>
#include <cstdio>
#include <charconv>
#include <fstream>
#include <limits>
#include <fmt/format.h>
#include <tbb/parallel_for.h>

namespace sphfx {

namespace fs = std::filesystem;

void writeObj(const fs::path& path, const TriangleMesh& m, const SurfaceMetadata& meta) {
    writeFileAtomically(path, [&](const fs::path& tmp) {
        std::FILE* f = std::fopen(tmp.c_str(), "wb");
        if (!f) throw IoError(fmt::format("{}: cannot create", tmp.string()));
        fmt::memory_buffer buf;
        fmt::format_to(std::back_inserter(buf), "# sphfx surface: frame {} time {} source {}\n# {} vertices, {} triangles\n",
                       meta.frame, meta.timeSeconds, meta.sourceCache, m.vertices.size(), m.triangles.size());
        auto put = [&](const fmt::memory_buffer& b) {
            if (std::fwrite(b.data(), 1, b.size(), f) != b.size()) {
                std::fclose(f);
                throw IoError(fmt::format("{}: write failed (disk full?)", tmp.string()));
            }
        };
        put(buf);
        // The lines are formatted in parallel, a batch of blocks at a time,
        // and written in order: the same bytes as one formatting pass.
        auto lines = [&](std::size_t count, auto&& line) {
            constexpr std::size_t kBlock = 16384, kBatch = 32;
            std::vector<fmt::memory_buffer> out(kBatch);
            for (std::size_t b0 = 0; b0 < count; b0 += kBlock * kBatch) {
                const std::size_t blocks = std::min(kBatch, (count - b0 + kBlock - 1) / kBlock);
                tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t k) {
                    fmt::memory_buffer& o = out[k];
                    o.clear();
                    const std::size_t lo = b0 + k * kBlock, hi = std::min(count, lo + kBlock);
                    for (std::size_t i = lo; i < hi; ++i) line(o, i);
                });
                for (std::size_t k = 0; k < blocks; ++k) put(out[k]);
            }
        };
        lines(m.vertices.size(), [&](fmt::memory_buffer& o, std::size_t i) {
            const auto& v = m.vertices[i];
            fmt::format_to(std::back_inserter(o), "v {} {} {}\n", v[0], v[1], v[2]);
        });
        lines(m.normals.size(), [&](fmt::memory_buffer& o, std::size_t i) {
            const auto& n = m.normals[i];
            fmt::format_to(std::back_inserter(o), "vn {} {} {}\n", n[0], n[1], n[2]);
        });
        lines(m.triangles.size(), [&](fmt::memory_buffer& o, std::size_t i) {  // 1-based; normal index = vertex index
            const auto& t = m.triangles[i];
            fmt::format_to(std::back_inserter(o), "f {0}//{0} {1}//{1} {2}//{2}\n", t[0] + 1, t[1] + 1, t[2] + 1);
        });
        if (std::fclose(f) != 0) throw IoError(fmt::format("{}: close failed", tmp.string()));
    });
}

void writePly(const fs::path& path, const TriangleMesh& m, const SurfaceMetadata& meta) {
    static_assert(std::endian::native == std::endian::little, "writePly writes the host's float and int bytes");
    if (m.vertices.size() > std::size_t(std::numeric_limits<int32_t>::max()))
        throw IoError(fmt::format("{}: {} vertices, more than a PLY int index holds", path.string(), m.vertices.size()));
    const bool vel = !m.velocities.empty();
    writeFileAtomically(path, [&](const fs::path& tmp) {
        std::FILE* f = std::fopen(tmp.c_str(), "wb");
        if (!f) throw IoError(fmt::format("{}: cannot create", tmp.string()));
        std::string buf = fmt::format(
            "ply\nformat binary_little_endian 1.0\ncomment sphfx surface: frame {} time {} source {}\n"
            "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n"
            "property float nx\nproperty float ny\nproperty float nz\n{}"
            "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            meta.frame, meta.timeSeconds, meta.sourceCache, m.vertices.size(),
            vel ? "property float vx\nproperty float vy\nproperty float vz\n" : "", m.triangles.size());
        auto put = [&](const void* p, std::size_t n) { buf.append(static_cast<const char*>(p), n); };
        auto flush = [&] {
            if (std::fwrite(buf.data(), 1, buf.size(), f) != buf.size()) {
                std::fclose(f);
                throw IoError(fmt::format("{}: write failed (disk full?)", tmp.string()));
            }
            buf.clear();
        };
        for (std::size_t i = 0; i < m.vertices.size(); ++i) {
            put(m.vertices[i].data(), 12);
            put(m.normals[i].data(), 12);
            if (vel) put(m.velocities[i].data(), 12);
            if (buf.size() > (1 << 20)) flush();
        }
        for (const auto& t : m.triangles) {
            const uint8_t three = 3;
            const int32_t idx[3] = {int32_t(t[0]), int32_t(t[1]), int32_t(t[2])};
            put(&three, 1);
            put(idx, 12);
            if (buf.size() > (1 << 20)) flush();
        }
        flush();
        if (std::fclose(f) != 0) throw IoError(fmt::format("{}: close failed", tmp.string()));
    });
}

bool isMeshExtension(const std::string& ext) { return ext == ".obj" || ext == ".ply"; }

void writeMesh(const fs::path& path, const TriangleMesh& m, const SurfaceMetadata& meta) {
    const std::string ext = path.extension().string();
    if (ext == ".ply") return writePly(path, m, meta);
    if (ext == ".obj") return writeObj(path, m, meta);
    throw IoError(fmt::format("{}: unknown mesh format '{}' (expected .obj or .ply)", path.string(), ext));
}

namespace {

/// Numbers of one OBJ line, read with from_chars (sscanf is ~5x slower on
/// million-triangle meshes).
struct ObjLine {
    const char* p;
    const char* end;
    void skipSpaces() {
        while (p < end && (*p == ' ' || *p == '\t')) ++p;
    }
    bool number(float& v) {
        skipSpaces();
        const auto r = std::from_chars(p, end, v);
        p = r.ptr;
        return r.ec == std::errc();
    }
    bool index(unsigned& v) {
        skipSpaces();
        const auto r = std::from_chars(p, end, v);
        p = r.ptr;
        return r.ec == std::errc();
    }
    /// Consume `s` if the line continues with it; otherwise leave the position.
    bool literal(const char* s) {
        const char* q = p;
        for (; *s; ++s, ++q)
            if (q >= end || *q != *s) return false;
        p = q;
        return true;
    }
};

TriangleMesh readObj(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(fmt::format("{}: cannot open mesh", path.string()));
    const std::string text((std::istreambuf_iterator<char>(in)), {});
    TriangleMesh m;
    std::size_t lineNo = 0;
    auto bad = [&](const char* what) {
        throw IoError(fmt::format("{}:{}: not an sphfx OBJ mesh ({})", path.string(), lineNo, what));
    };
    unsigned long nv = 0, nt = 0;
    bool counted = false;
    for (std::size_t at = 0; at < text.size();) {
        const std::size_t eol = std::min(text.find('\n', at), text.size());
        ObjLine l{text.data() + at, text.data() + eol};
        at = eol + 1;
        ++lineNo;
        if (l.end - l.p < 2) continue;
        std::array<float, 3> a{};
        if (l.p[0] == '#') {
            if (std::sscanf(std::string(l.p, l.end).c_str(), "# %lu vertices, %lu triangles", &nv, &nt) == 2) counted = true;
        } else if (l.literal("v ")) {
            if (!l.number(a[0]) || !l.number(a[1]) || !l.number(a[2])) bad("bad vertex");
            m.vertices.push_back(a);
        } else if (l.literal("vn ")) {
            if (!l.number(a[0]) || !l.number(a[1]) || !l.number(a[2])) bad("bad normal");
            m.normals.push_back(a);
        } else if (l.literal("f ")) {
            std::array<uint32_t, 3> t{};
            for (int k = 0; k < 3; ++k) {
                unsigned i = 0, n = 0;
                if (!l.index(i) || !l.literal("//") || !l.index(n)) bad("bad face");
                if (i == 0 || i > m.vertices.size()) bad("face index out of range");
                t[std::size_t(k)] = i - 1;
            }
            m.triangles.push_back(t);
        }
    }
    // writeObj states the counts up front: fewer lines is a truncated file.
    if (counted && (m.vertices.size() != nv || m.triangles.size() != nt))
        throw IoError(fmt::format("{}: truncated OBJ mesh ({} of {} vertices, {} of {} triangles)", path.string(),
                                  m.vertices.size(), nv, m.triangles.size(), nt));
    if (!m.normals.empty() && m.normals.size() != m.vertices.size()) {
        throw IoError(fmt::format("{}: not an sphfx OBJ mesh ({} normals for {} vertices)", path.string(),
                                  m.normals.size(), m.vertices.size()));
    }
    return m;
}

TriangleMesh readPly(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(fmt::format("{}: cannot open mesh", path.string()));
    auto bad = [&](const std::string& what) {
        throw IoError(fmt::format("{}: not an sphfx PLY mesh ({})", path.string(), what));
    };
    std::string line;
    std::size_t nv = 0, nf = 0, props = 0;
    bool inVertex = false, binary = false;
    while (std::getline(in, line) && line != "end_header") {
        if (line == "format binary_little_endian 1.0") binary = true;
        if (line.rfind("element vertex ", 0) == 0) nv = std::stoul(line.substr(15)), inVertex = true;
        else if (line.rfind("element face ", 0) == 0) nf = std::stoul(line.substr(13)), inVertex = false;
        else if (inVertex && line.rfind("property float ", 0) == 0) ++props;
    }
    if (!in || !binary || (props != 6 && props != 9)) bad("header");
    const auto body = std::uintmax_t(fs::file_size(path)) - std::uintmax_t(in.tellg());
    if (double(nv) * double(4 * props) + double(nf) * 13.0 > double(body)) bad("truncated");
    TriangleMesh m;
    m.vertices.resize(nv);
    m.normals.resize(nv);
    if (props == 9) m.velocities.resize(nv);
    for (std::size_t i = 0; i < nv; ++i) {
        in.read(reinterpret_cast<char*>(m.vertices[i].data()), 12);
        in.read(reinterpret_cast<char*>(m.normals[i].data()), 12);
        if (props == 9) in.read(reinterpret_cast<char*>(m.velocities[i].data()), 12);
    }
    m.triangles.resize(nf);
    for (std::size_t i = 0; i < nf; ++i) {
        uint8_t count = 0;
        int32_t idx[3];
        in.read(reinterpret_cast<char*>(&count), 1);
        in.read(reinterpret_cast<char*>(idx), 12);
        if (!in) bad("truncated");
        if (count != 3) bad("a face is not a triangle");
        for (int k = 0; k < 3; ++k) {
            if (idx[k] < 0 || std::size_t(idx[k]) >= nv) bad("face index out of range");
            m.triangles[i][std::size_t(k)] = uint32_t(idx[k]);
        }
    }
    if (!in) bad("truncated");
    return m;
}

} // namespace

TriangleMesh readMesh(const fs::path& path) {
    const std::string ext = path.extension().string();
    if (ext == ".ply") return readPly(path);
    if (ext == ".obj") return readObj(path);
    throw IoError(fmt::format("{}: unknown mesh format '{}' (expected .obj or .ply)", path.string(), ext));
}

void writeSurfaceVdb(const fs::path& path, const SurfaceResult& r, const SurfaceMetadata& meta) {
    openvdb::GridCPtrVec grids;
    auto tag = [&](openvdb::GridBase& g) {
        g.insertMeta("frame", openvdb::Int32Metadata(meta.frame));
        g.insertMeta("time", openvdb::DoubleMetadata(meta.timeSeconds));
        g.insertMeta("source_cache", openvdb::StringMetadata(meta.sourceCache));
    };
    tag(*r.density);
    tag(*r.levelSet);
    grids.push_back(r.density);
    grids.push_back(r.levelSet);
    if (r.velocity) {
        tag(*r.velocity);
        grids.push_back(r.velocity);
    }
    writeFileAtomically(path, [&](const fs::path& tmp) { writeVdbFile(tmp, grids); });
}

namespace {
/// One per-vertex property of the points PLY.
struct PointColumn {
    const char* name;
    const char* type;  // PLY type: float, int, uchar
    std::size_t bytes;
};
/// The columns, in file order (writePointsPly), of a frame with or without
/// the optional arrays.
std::vector<PointColumn> pointColumns(bool pressure, bool fluid, bool lifeLeft) {
    std::vector<PointColumn> c;
    for (const char* n : {"x", "y", "z", "vx", "vy", "vz", "density"}) c.push_back({n, "float", 4});
    if (pressure) c.push_back({"pressure", "float", 4});
    c.push_back({"id", "int", 4});
    if (fluid) c.push_back({"fluid", "uchar", 1});
    if (lifeLeft) c.push_back({"life_left", "float", 4});
    return c;
}
std::vector<PointColumn> pointColumns(const ParticleFrame& p) {
    return pointColumns(!p.pressure.empty(), !p.fluid.empty(), !p.death.empty());
}
} // namespace

std::size_t pointsPlyBytesPerParticle(bool pressure, bool fluid, bool lifeLeft) {
    std::size_t row = 0;
    for (const PointColumn& c : pointColumns(pressure, fluid, lifeLeft)) row += c.bytes;
    return row;
}

void writePointsPly(const fs::path& path, const ParticleFrame& p, const SurfaceMetadata& meta) {
    static_assert(std::endian::native == std::endian::little, "writePointsPly writes the host's float and int bytes");
    if (p.size() > std::size_t(std::numeric_limits<int32_t>::max()))
        throw IoError(fmt::format("{}: {} particles, more than a PLY vertex count holds here", path.string(), p.size()));
    const std::vector<PointColumn> cols = pointColumns(p);
    std::string header = fmt::format("ply\nformat binary_little_endian 1.0\ncomment sphfx points: frame {} time {} source {}\n"
                                     "element vertex {}\n",
                                     meta.frame, meta.timeSeconds, meta.sourceCache, p.size());
    std::size_t row = 0;
    for (const PointColumn& c : cols) {
        header += fmt::format("property {} {}\n", c.type, c.name);
        row += c.bytes;
    }
    header += "end_header\n";
    const double t = meta.timeSeconds;  // life_left as the cache computes it
    writeFileAtomically(path, [&](const fs::path& tmp) {
        std::FILE* f = std::fopen(tmp.c_str(), "wb");
        if (!f) throw IoError(fmt::format("{}: cannot create", tmp.string()));
        auto write = [&](const void* data, std::size_t n) {
            if (std::fwrite(data, 1, n, f) != n) {
                std::fclose(f);
                throw IoError(fmt::format("{}: write failed (disk full?)", tmp.string()));
            }
        };
        write(header.data(), header.size());
        // Rows in blocks of 64k particles, each block filled in parallel.
        constexpr std::size_t kBlock = 1 << 16;
        std::vector<char> buf(kBlock * row);
        for (std::size_t b = 0; b < p.size(); b += kBlock) {
            const std::size_t e = std::min(p.size(), b + kBlock);
            tbb::parallel_for(tbb::blocked_range<std::size_t>(b, e, 4096), [&](const auto& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    char* o = buf.data() + (i - b) * row;
                    auto put = [&](const auto v) {
                        std::memcpy(o, &v, sizeof v);
                        o += sizeof v;
                    };
                    for (const float v : {p.px[i], p.py[i], p.pz[i], p.vx[i], p.vy[i], p.vz[i], p.density[i]}) put(v);
                    if (!p.pressure.empty()) put(p.pressure[i]);
                    put(int32_t(p.id[i]));
                    if (!p.fluid.empty()) put(p.fluid[i]);
                    if (!p.death.empty()) put(std::isinf(p.death[i]) ? -1.f : float(p.death[i] - t));
                }
            });
            write(buf.data(), (e - b) * row);
        }
        if (std::fclose(f) != 0) throw IoError(fmt::format("{}: close failed", tmp.string()));
    });
}

ParticleFrame readPointsPly(const fs::path& path, double* timeSeconds) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(fmt::format("{}: cannot open points", path.string()));
    auto bad = [&](const std::string& what) {
        throw IoError(fmt::format("{}: not an sphfx PLY point file ({})", path.string(), what));
    };
    std::string line;
    std::size_t n = 0;
    bool binary = false, vertex = false;
    double time = 0;
    std::vector<std::pair<std::string, std::string>> props;  // type, name
    while (std::getline(in, line) && line != "end_header") {
        if (line == "format binary_little_endian 1.0") binary = true;
        else if (line.rfind("comment sphfx points: ", 0) == 0) {
            const auto at = line.find(" time ");
            if (at != std::string::npos) time = std::strtod(line.c_str() + at + 6, nullptr);
        } else if (line.rfind("element vertex ", 0) == 0) n = std::stoul(line.substr(15)), vertex = true;
        else if (line.rfind("element ", 0) == 0) bad("an element other than vertex");
        else if (line.rfind("property ", 0) == 0) {
            const auto sp = line.find(' ', 9);
            if (sp == std::string::npos) bad("header");
            props.emplace_back(line.substr(9, sp - 9), line.substr(sp + 1));
        }
    }
    if (!in || !binary || !vertex) bad("header");
    auto has = [&](const char* name) {
        return std::any_of(props.begin(), props.end(), [&](const auto& q) { return q.second == name; });
    };
    const bool fluid = has("fluid"), life = has("life_left");
    ParticleFrame p;
    if (has("pressure")) p.pressure.resize(n);
    if (fluid) p.fluid.resize(n);
    if (life) p.death.resize(n);
    for (auto* a : {&p.px, &p.py, &p.pz, &p.vx, &p.vy, &p.vz, &p.density}) a->resize(n);
    p.id.resize(n);
    const std::vector<PointColumn> want = pointColumns(p);
    if (want.size() != props.size()) bad("properties");
    std::size_t row = 0;
    for (std::size_t k = 0; k < want.size(); ++k) {
        if (props[k].first != want[k].type || props[k].second != want[k].name) bad("property " + props[k].second);
        row += want[k].bytes;
    }
    const auto body = std::uintmax_t(fs::file_size(path)) - std::uintmax_t(in.tellg());
    if (double(n) * double(row) != double(body)) bad(fmt::format("{} bytes of rows, expected {}", body, n * row));
    std::vector<char> r(row);
    for (std::size_t i = 0; i < n; ++i) {
        in.read(r.data(), std::streamsize(row));
        const char* o = r.data();
        auto get = [&](auto& v) {
            std::memcpy(&v, o, sizeof v);
            o += sizeof v;
        };
        for (auto* a : {&p.px, &p.py, &p.pz, &p.vx, &p.vy, &p.vz, &p.density}) get((*a)[i]);
        if (!p.pressure.empty()) get(p.pressure[i]);
        int32_t id;
        get(id);
        p.id[i] = uint32_t(id);
        if (fluid) get(p.fluid[i]);
        if (life) {
            float left;
            get(left);
            p.death[i] = left < 0.f ? std::numeric_limits<float>::infinity() : float(time + left);
        }
    }
    if (!in) bad("truncated");
    if (timeSeconds) *timeSeconds = time;
    p.timeSeconds = time;
    return p;
}

} // namespace sphfx
