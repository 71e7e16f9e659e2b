add_library(sphfx_sim STATIC
  analysis.cpp
  dfsph.cpp
  neighbor_grid.cpp
  reference_scenes.cpp
  scene.cpp
  solver.cpp
  sources.cpp
  slabs.cpp
  sph_core.cpp
  wcsph.cpp)
target_include_directories(sphfx_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sphfx_sim PUBLIC TBB::tbb PRIVATE fmt::fmt sphfx_warnings sphfx_opt)
