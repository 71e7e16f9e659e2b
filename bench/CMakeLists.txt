add_executable(bench_solver bench_solver.cpp)
target_link_libraries(bench_solver PRIVATE sphfx_sim TBB::tbb sphfx_warnings sphfx_opt)
add_executable(bench_surface bench_surface.cpp)
target_link_libraries(bench_surface PRIVATE sphfx_surface sphfx_sim OpenVDB::openvdb TBB::tbb sphfx_warnings sphfx_opt)
