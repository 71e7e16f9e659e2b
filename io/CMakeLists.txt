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
  vdb_file.cpp
  vdb_uuid.cpp
  yaml_reader.cpp)
target_include_directories(sphfx_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
if(SPHFX_SANITIZE)
  # The CGAL adapter at -O0 in the sanitizer tree: checked all the same, and
  # it compiled in 229 s at -O1 (117 s at -O0 measured side by side against
  # 191 s), the longest file of the CI build; it runs on meshes of a few
  # thousand triangles in the tests.
  set_source_files_properties(mesh_check.cpp PROPERTIES COMPILE_OPTIONS -O0)
endif()
target_link_libraries(sphfx_io
  PUBLIC sphfx_sim sphfx_surface
  PRIVATE OpenVDB::openvdb yaml-cpp fmt::fmt ${XXHASH_LIB} assimp::assimp CGAL::CGAL PNG::PNG sphfx_warnings)
