add_library(craneassist_bench bench/bench_model.cpp)
target_link_libraries(craneassist_bench PUBLIC crane_model)

add_executable(craneassist main.cpp paths.cpp)
target_compile_definitions(craneassist PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
target_link_libraries(craneassist PRIVATE crane_sim craneassist_bench CLI11::CLI11)
install(TARGETS craneassist RUNTIME DESTINATION bin)
