#include "surface_io.h"

#include "atomic_file.h"
#include "errors.h"
#include "vdb_uuid.h"
#include "surfacer.h"

#include <cstdio>
#include <fmt/format.h>

namespace sphfx {

namespace fs = std::filesystem;

void writeObj(const fs::path& path, const TriangleMesh& m, const SurfaceMetadata& meta) {
    writeFileAtomically(path, [&](const fs::path& tmp) {
        std::FILE* f = std::fopen(tmp.c_str(), "wb");
        if (!f) throw IoError(fmt::format("{}: cannot create", tmp.string()));
        fmt::memory_buffer buf;
        fmt::format_to(std::back_inserter(buf), "# sphfx surface: frame {} time {} source {}\n# {} vertices, {} triangles\n",
                       meta.frame, meta.timeSeconds, meta.sourceCache, m.vertices.size(), m.triangles.size());
        auto flush = [&] {
            if (std::fwrite(buf.data(), 1, buf.size(), f) != buf.size()) {
                std::fclose(f);
                throw IoError(fmt::format("{}: write failed (disk full?)", tmp.string()));
            }
            buf.clear();
        };
        for (const auto& v : m.vertices) {
            fmt::format_to(std::back_inserter(buf), "v {} {} {}\n", v[0], v[1], v[2]);
            if (buf.size() > (1 << 20)) flush();
        }
        for (const auto& n : m.normals) {
            fmt::format_to(std::back_inserter(buf), "vn {} {} {}\n", n[0], n[1], n[2]);
            if (buf.size() > (1 << 20)) flush();
        }
        for (const auto& t : m.triangles) {  // OBJ indices are 1-based; normal index = vertex index
            fmt::format_to(std::back_inserter(buf), "f {0}//{0} {1}//{1} {2}//{2}\n", t[0] + 1, t[1] + 1, t[2] + 1);
            if (buf.size() > (1 << 20)) flush();
        }
        flush();
        if (std::fclose(f) != 0) throw IoError(fmt::format("{}: close failed", tmp.string()));
    });
}

void writeSurfaceVdb(const fs::path& path, const SurfaceResult& r, const SurfaceMetadata& meta) {
    openvdb::GridPtrVec grids;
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
    writeFileAtomically(path, [&](const fs::path& tmp) {
        openvdb::io::File file(tmp.string());
        file.write(grids);
        file.close();
        stampContentUuid(tmp);
    });
}

} // namespace sphfx
