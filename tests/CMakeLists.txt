include(GoogleTest)

function(sphfx_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE sphfx_pipeline sphfx_io sphfx_sim GTest::gtest_main TBB::tbb fmt::fmt sphfx_warnings sphfx_opt)
  target_compile_definitions(${name} PRIVATE
    SPHFX_VALIDATION_DIR="${PROJECT_SOURCE_DIR}/tests/data/validation"
    SPHFX_BINARY="$<TARGET_FILE:sphfx>"
    SPHFX_CONFIGS_DIR="${PROJECT_SOURCE_DIR}/configs"
    SPHFX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endfunction()

# Solver tests link the simulation library only (no io, no OpenVDB).
function(sphfx_sim_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE sphfx_sim GTest::gtest_main TBB::tbb fmt::fmt sphfx_warnings sphfx_opt)
  target_compile_definitions(${name} PRIVATE SPHFX_VALIDATION_DIR="${PROJECT_SOURCE_DIR}/tests/data/validation")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endfunction()

sphfx_sim_test(test_kernels sim/test_kernels.cpp)
sphfx_sim_test(test_neighbor_grid sim/test_neighbor_grid.cpp)
sphfx_sim_test(test_solver sim/test_solver.cpp)
sphfx_sim_test(test_dam_break sim/test_dam_break.cpp)
sphfx_test(test_extremes sim/test_extremes.cpp)
sphfx_test(test_scene sim/test_scene.cpp)
sphfx_sim_test(test_viscous sim/test_viscous.cpp)
sphfx_sim_test(test_dfsph sim/test_dfsph.cpp)
sphfx_test(test_frame_range io/test_frame_range.cpp)
sphfx_test(test_shot io/test_shot.cpp)
sphfx_test(test_shot_keys io/test_shot_keys.cpp)
target_link_libraries(test_shot_keys PRIVATE yaml-cpp)
# The README's and docs/' relative links and anchors (no library of the tree).
add_executable(test_docs io/test_docs.cpp)
target_link_libraries(test_docs PRIVATE GTest::gtest_main sphfx_warnings)
target_compile_definitions(test_docs PRIVATE SPHFX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(test_docs DISCOVERY_TIMEOUT 60)
sphfx_test(test_particle_cache io/test_particle_cache.cpp)
target_link_libraries(test_particle_cache PRIVATE ${XXHASH_LIB})
sphfx_test(test_render io/test_render.cpp)
sphfx_test(test_mesh_import io/test_mesh_import.cpp)
target_link_libraries(test_mesh_import PRIVATE sphfx_surface assimp::assimp)
sphfx_test(test_cli pipeline/test_cli.cpp)
add_dependencies(test_cli sphfx)

find_package(CGAL REQUIRED)
sphfx_test(test_surface surface/test_surface.cpp)
target_link_libraries(test_surface PRIVATE sphfx_surface CGAL::CGAL)
sphfx_test(test_surface_io surface/test_surface_io.cpp)
target_link_libraries(test_surface_io PRIVATE sphfx_surface OpenVDB::openvdb assimp::assimp)
if(SPHFX_SANITIZE)
  # OpenVDB templates instantiated in the test itself: 110 s to compile at
  # -O1 under the sanitizers; it runs in ~1 s. (test_surface.cpp at -O0 was
  # tried: 27 s less to compile, 9 min more to run, its CGAL checks.)
  set_source_files_properties(surface/test_surface_io.cpp PROPERTIES COMPILE_OPTIONS -O0)
endif()
sphfx_test(test_resume pipeline/test_resume.cpp)
sphfx_test(test_preroll pipeline/test_preroll.cpp)
sphfx_test(test_scene_shots pipeline/test_scene_shots.cpp)
sphfx_test(test_study pipeline/test_study.cpp)
add_dependencies(test_study sphfx)
add_dependencies(test_resume sphfx)

# A real Slurm started by the test (as root; installs slurmctld/slurmd/munge
# from Debian when missing). Exit 77 = skipped when not root.
add_test(NAME Farm.SlurmSubmitFailAndResubmit
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/farm/slurm_farm_test.sh $<TARGET_FILE:sphfx>)
set_tests_properties(Farm.SlurmSubmitFailAndResubmit PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 COST 30)

# sphfx sim over MPI ranks (mpirun, oversubscribed on 2 cores) against one
# process: caches compared byte for byte (tests/mpi/mpi_ranks_test.sh).
set(MPI_CXX_SKIP_MPICXX ON)
find_package(MPI REQUIRED COMPONENTS CXX)
foreach(mode dam_break scene dfsph preroll torus jet fluids resume kill sigterm failure)
  add_test(NAME Mpi.RanksGiveOneProcessCaches.${mode}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/mpi/mpi_ranks_test.sh $<TARGET_FILE:sphfx> ${MPIEXEC_EXECUTABLE}
                   ${PROJECT_SOURCE_DIR}/configs ${mode})
  # COST (seconds, roughly): a clean clone has no timings yet, and ctest
  # would start these last, one long run ending the suite alone.
  set_tests_properties(Mpi.RanksGiveOneProcessCaches.${mode} PROPERTIES TIMEOUT 900 COST 20)
  if(SPHFX_SANITIZE)
    # Address and UB checks stay on; leak checks off: OpenMPI 4.1.4 leaves
    # its own allocations at MPI_Finalize from plugins it has unloaded by
    # then (reported as "<unknown module>", no frame to suppress by). The
    # split over ranks itself runs with leak checks in Ranks.* (threads).
    set_tests_properties(Mpi.RanksGiveOneProcessCaches.${mode} PROPERTIES
      ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:strict_string_checks=1:check_initialization_order=1")
  endif()
endforeach()
sphfx_sim_test(test_slabs sim/test_slabs.cpp)
sphfx_sim_test(test_ranks sim/test_ranks.cpp)
