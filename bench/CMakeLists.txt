add_executable(bench_solver bench_solver.cpp)
target_link_libraries(bench_solver PRIVATE sphfx_sim TBB::tbb sphfx_warnings sphfx_opt)
