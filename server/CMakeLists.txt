add_library(craneassist_bench bench/bench_model.cpp bench/bench_edf.cpp bench/bench_plan.cpp bench/bench_mpc.cpp)
target_link_libraries(craneassist_bench PUBLIC crane_model perception planning planning_ompl mpc crane_sim)
target_include_directories(craneassist_bench PRIVATE ${DYNAMICEDT3D_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(craneassist_bench PRIVATE ${DYNAMICEDT3D_LIBRARIES} ${OCTOMAP_LIBRARIES})

add_executable(craneassist main.cpp paths.cpp edf_command.cpp plan_command.cpp)
target_compile_definitions(craneassist PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
target_link_libraries(craneassist PRIVATE crane_sim perception planning craneassist_bench CLI11::CLI11)
install(TARGETS craneassist RUNTIME DESTINATION bin)
