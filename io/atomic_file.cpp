#include "atomic_file.h"

#include "errors.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fmt/format.h>
#include <fstream>

namespace sphfx {

namespace fs = std::filesystem;

fs::path temporaryPathFor(const fs::path& target) {
    return target.parent_path() / fmt::format(".{}.tmp.{}", target.filename().string(), ::getpid());
}

std::size_t removeStaleTemporaries(const fs::path& dir) {
    std::size_t removed = 0;
    std::error_code ec;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string n = it->path().filename().string();
        const auto at = n.rfind(".tmp.");
        if (n.empty() || n[0] != '.' || at == std::string::npos) continue;
        const long pid = std::strtol(n.c_str() + at + 5, nullptr, 10);
        if (pid <= 0 || (::kill(pid_t(pid), 0) != 0 && errno == ESRCH)) {
            std::error_code rm;
            removed += fs::remove(it->path(), rm) ? 1 : 0;
        }
    }
    return removed;
}

namespace {
void syncPath(const fs::path& p, bool directory) {
    const int fd = ::open(p.c_str(), directory ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
    if (fd < 0) throw IoError(fmt::format("{}: cannot open to flush ({})", p.string(), std::strerror(errno)));
    const int rc = ::fsync(fd);
    const int err = errno;
    ::close(fd);
    if (rc != 0 && !directory) throw IoError(fmt::format("{}: flush to disk failed ({})", p.string(), std::strerror(err)));
}
} // namespace

void writeFileAtomically(const fs::path& target, const std::function<void(const fs::path&)>& write) {
    std::error_code ec;
    fs::create_directories(target.parent_path(), ec);
    if (ec) throw IoError(fmt::format("{}: cannot create folder ({})", target.parent_path().string(), ec.message()));
    const fs::path tmp = temporaryPathFor(target);
    try {
        write(tmp);
        syncPath(tmp, false);
        fs::rename(tmp, target);
    } catch (const IoError& e) {
        fs::remove(tmp, ec);
        // Name the file the user knows, not the temporary one beside it.
        std::string msg = e.what();
        for (std::size_t at; (at = msg.find(tmp.string())) != std::string::npos;)
            msg.replace(at, tmp.string().size(), target.string());
        throw IoError(msg);
    } catch (const std::exception& e) {
        fs::remove(tmp, ec);
        throw IoError(fmt::format("{}: write failed ({})", target.string(), e.what()));
    }
    syncPath(target.parent_path(), true);
}

void writeTextAtomically(const fs::path& target, const std::string& text) {
    writeFileAtomically(target, [&](const fs::path& tmp) {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) throw IoError(fmt::format("{}: cannot create ({})", tmp.string(), std::strerror(errno)));
        out.write(text.data(), std::streamsize(text.size()));
        out.flush();
        if (!out) throw IoError(fmt::format("{}: write failed ({})", tmp.string(), std::strerror(errno)));
    });
}

} // namespace sphfx
