#include "file_lock.h"

#include "errors.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <fmt/format.h>
#include <string>

namespace sphfx {

FileLock::FileLock(const std::filesystem::path& path) {
    std::filesystem::create_directories(path.parent_path());
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT, 0644);
    if (fd_ < 0) throw IoError(fmt::format("{}: cannot create lock file", path.string()));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
        ::close(fd_);
        fd_ = -1;
        return;
    }
    const std::string pid = std::to_string(::getpid()) + "\n";  // for people looking at the file
    if (::ftruncate(fd_, 0) == 0 && ::write(fd_, pid.data(), pid.size()) < 0) {
    }
}

FileLock::~FileLock() {
    if (fd_ >= 0) ::close(fd_);
}

} // namespace sphfx
