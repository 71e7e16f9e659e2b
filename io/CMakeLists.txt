add_library(sphfx_io STATIC
  atomic_file.cpp
  checkpoint.cpp
  content_hash.cpp
  frame_range.cpp
  image.cpp
  key_table.cpp
  mesh_check.cpp
  mesh_import.cpp
  particle_cache.cpp
  render.cpp
  shot.cpp
  shot_keys.cpp
  surface_io.cpp
  vdb_uuid.cpp
  yaml_reader.cpp)
target_include_directories(sphfx_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sphfx_io
  PUBLIC sphfx_sim sphfx_surface
  PRIVATE OpenVDB::openvdb yaml-cpp fmt::fmt ${XXHASH_LIB} assimp::assimp CGAL::CGAL PNG::PNG sphfx_warnings)
