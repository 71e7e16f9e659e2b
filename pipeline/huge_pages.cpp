#include "huge_pages.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>

#include <gnu/libc-version.h>
#include <unistd.h>

namespace sphfx {

namespace {
constexpr const char* kTunable = "glibc.malloc.hugetlb";
constexpr const char* kGuard = "SPHFX_HUGE_PAGES_REEXEC";  // set before the re-execution: never twice

/// The kernel's mode: the bracketed word of the sysfs file ("always",
/// "madvise", "never"), or "" where there is none.
std::string kernelMode() {
    std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
    std::string s;
    std::getline(in, s);
    const auto a = s.find('['), b = s.find(']');
    return a != std::string::npos && b != std::string::npos && b > a ? s.substr(a + 1, b - a - 1) : std::string();
}

bool tunableSet() {
    const char* t = std::getenv("GLIBC_TUNABLES");
    return t && std::strstr(t, kTunable) != nullptr;
}

bool glibcHasTunable() {  // 2.35 and later
    int major = 0, minor = 0;
    return std::sscanf(gnu_get_libc_version(), "%d.%d", &major, &minor) == 2 &&
           (major > 2 || (major == 2 && minor >= 35));
}

bool sanitized() {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    return true;
#else
    return false;
#endif
}
} // namespace

void reexecWithHugePages(char** argv) {
    if (std::getenv(kGuard)) {  // this is the second execution: the programs it starts need no guard
        unsetenv(kGuard);
        return;
    }
    const char* opt = std::getenv("SPHFX_HUGE_PAGES");
    if ((opt && std::strcmp(opt, "0") == 0) || sanitized() || tunableSet() ||
        !glibcHasTunable() || kernelMode() != "madvise")
        return;
    const char* old = std::getenv("GLIBC_TUNABLES");
    std::string t = old && *old ? std::string(old) + ":" : std::string();
    t += std::string(kTunable) + "=1";
    const std::string keep = old ? old : "";
    if (setenv("GLIBC_TUNABLES", t.c_str(), 1) != 0 || setenv(kGuard, "1", 1) != 0) return;
    execv("/proc/self/exe", argv);
    // Not executed again (no /proc, say): go on as we are, without the
    // tunable in the environment of the programs this one starts.
    if (old) setenv("GLIBC_TUNABLES", keep.c_str(), 1);
    else unsetenv("GLIBC_TUNABLES");
    unsetenv(kGuard);
}

std::string hugePageMode() {
    if (sanitized()) return "off";
    const std::string k = kernelMode();
    if (k == "always") return "kernel";
    const char* t = std::getenv("GLIBC_TUNABLES");
    if (k == "madvise" && glibcHasTunable() && t && std::strstr(t, (std::string(kTunable) + "=1").c_str()))
        return "malloc";
    return "off";
}

} // namespace sphfx
