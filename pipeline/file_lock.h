/// @file file_lock.h
/// @brief An exclusive advisory lock (flock) on a file. The kernel releases
/// it when the process dies, so a killed run never leaves a stale lock.
#pragma once

#include <filesystem>

namespace sphfx {

class FileLock {
public:
    /// Try to take the lock without waiting; `held()` says whether it was.
    explicit FileLock(const std::filesystem::path& path);
    ~FileLock();
    FileLock(const FileLock&) = delete;
    FileLock& operator=(const FileLock&) = delete;
    bool held() const { return fd_ >= 0; }

private:
    int fd_ = -1;
};

} // namespace sphfx
