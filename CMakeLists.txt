cmake_minimum_required(VERSION 3.25)
# The version is part of every stage's parameter hash (manifests): raise it
# whenever a change alters what a shot simulates or surfaces, so frames made
# by an older build are recomputed instead of mixed into a sequence.
# 0.2.0: collider boundary samples carry interpolated pressures (Adami 2012).
# 0.3.0: solver.method dfsph is a shot method; its keys are in the simulation hash.
# 0.3.1: colliders keep particles s/4 off their surface (was s/2).
# 0.3.2: DFSPH sums its recorded neighbours in four interleaved partial sums,
#        its density pass in one vector loop over the candidates.
# 0.3.3: a disc emitter whose velocity leaves the disc emits on a lattice of
#        the spacing (was: random points on the disc).
# 0.3.4: DFSPH's divergence solve leaves particles next to collider samples
#        uncorrected (as at a free surface).
# 0.3.5: a disc emitter's lattice point moves all its particles along the
#        stream by one phase of its own (was: a phase per particle).
# 0.3.6: WCSPH's pair loops see only the candidates within h of the cell's
#        box (the same non-zero terms, summed in other lanes: last bits).
# 0.3.7: solver.preroll; DFSPH's Jacobi relaxation lowered below 1/2 where
#        a wide kernel (kernel_ratio >= ~2.3) made 1/2 diverge (h = 2 s: the same).
# 0.3.8: emitters add no particle where fluid already fills its place
#        (was: added on top, at up to twice the density).
# 0.3.9: DFSPH caches carry each particle's own pressure (was: the frame-end
#        sort left it in the order before the sort); VDB writes checked.
project(sphfx VERSION 0.3.9 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Each machine builds its own binary (scripts/run, scripts/test), so tuning for
# the build host is on by default; turn it off for binaries shipped elsewhere.
option(SPHFX_NATIVE "Compile for the build machine's CPU (-march=native)" ON)
option(SPHFX_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SPHFX_BUILD_BENCH "Build the benchmark binaries" ON)
# AddressSanitizer + UndefinedBehaviorSanitizer for the whole tree (scripts/test
# runs the suite under them too). Any report aborts the test that made it.
option(SPHFX_SANITIZE "Build with -fsanitize=address,undefined" OFF)
if(SPHFX_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined -fno-sanitize-recover=all)
endif()

# Warnings live on an INTERFACE target that every project target links.
add_library(sphfx_warnings INTERFACE)
target_compile_options(sphfx_warnings INTERFACE -Wall -Wextra)
add_library(sphfx_opt INTERFACE)
# -fopenmp-simd lets `#pragma omp simd reduction` vectorise the neighbour sums
# without -ffast-math; no OpenMP runtime is linked. -fno-math-errno lets sqrt
# vectorise (nothing here reads errno).
target_compile_options(sphfx_opt INTERFACE -fopenmp-simd -fno-math-errno $<$<BOOL:${SPHFX_NATIVE}>:-march=native>)

find_program(MOLD_LINKER mold)
if(MOLD_LINKER)
  add_link_options(-fuse-ld=mold)
endif()

find_package(TBB CONFIG REQUIRED)            # before OpenVDB (see BUILD-NOTES)
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
find_library(XXHASH_LIB xxhash REQUIRED)
find_package(assimp REQUIRED)
find_package(CGAL REQUIRED)
find_package(PNG REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_subdirectory(sim)
add_subdirectory(surface)
add_subdirectory(io)
add_subdirectory(pipeline)

if(SPHFX_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(SPHFX_BUILD_BENCH)
  add_subdirectory(bench)
endif()
