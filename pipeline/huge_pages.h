/// @file huge_pages.h
/// @brief malloc on transparent huge pages where the kernel gives them only
/// on request.
///
/// Debian's and Ubuntu's kernels set /sys/kernel/mm/transparent_hugepage/
/// enabled to `madvise`: memory gets 2 MiB pages only if it asks. glibc's
/// malloc asks when the tunable glibc.malloc.hugetlb=1 is set (glibc 2.35
/// and later), which can only be given in the environment at start-up. On
/// this project's machine, a virtualised kernel, first-touch page faults
/// were 10-15 % of a 10M-particle frame's CPU time, and reading its 264 MB
/// cache took 3.2 s with 4 KiB pages and 0.6 s with huge pages
/// (docs/surfacing.md).
#pragma once

#include <string>

namespace sphfx {

/// First thing in main: when the kernel's mode is `madvise`, the tunable is
/// not set, glibc knows it and SPHFX_HUGE_PAGES is not 0, executes this
/// program again (same pid, arguments and environment) with the tunable
/// added to GLIBC_TUNABLES. Returns when nothing is to be done or the
/// execution failed (then the run goes on with 4 KiB pages). Not under the
/// sanitizers, which bring their own allocator.
void reexecWithHugePages(char** argv);

/// How this process's memory is paged, for the logs: "kernel" (the kernel
/// gives huge pages to all memory), "malloc" (malloc asks for them), "off".
std::string hugePageMode();

} // namespace sphfx
