configure_file(version.h.in ${CMAKE_CURRENT_BINARY_DIR}/version.h @ONLY)

add_library(sphfx_pipeline STATIC
  farm.cpp
  file_lock.cpp
  frame_jobs.cpp
  huge_pages.cpp
  interrupt.cpp
  mpi_comm.cpp
  preview_stage.cpp
  shell.cpp
  progress.cpp
  sim_stage.cpp
  study.cpp
  surface_stage.cpp)
target_include_directories(sphfx_pipeline PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(sphfx_pipeline
  PUBLIC sphfx_io
  PRIVATE nlohmann_json::nlohmann_json fmt::fmt sphfx_warnings)

add_executable(sphfx main.cpp)
target_link_libraries(sphfx PRIVATE sphfx_pipeline CLI11::CLI11 fmt::fmt TBB::tbb sphfx_warnings)
set_target_properties(sphfx PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_compile_definitions(sphfx_pipeline PRIVATE SPHFX_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
target_link_libraries(sphfx_pipeline PRIVATE yaml-cpp)
# OpenMPI (libopenmpi-dev): `sphfx sim` over several ranks (mpi_comm.h). Its
# C API only (MPI_CXX_SKIP_MPICXX: not the deprecated C++ bindings), in one
# translation unit.
set(MPI_CXX_SKIP_MPICXX ON)
find_package(MPI REQUIRED COMPONENTS CXX)
target_link_libraries(sphfx_pipeline PRIVATE MPI::MPI_CXX)
