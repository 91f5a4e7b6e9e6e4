# record/: MCAP recordings (the Foxglove format): McapWriter writes one indexed file,
# Recorder feeds it from any thread through a bounded queue and rotates files in a folder.
# Its only dependency is zlib (the CRC-32 of chunks, the data section and the summary).
find_package(ZLIB QUIET)
craneassist_require(ZLIB_FOUND "zlib" zlib1g-dev)

add_library(record mcap_writer.cpp recorder.cpp)
target_link_libraries(record PUBLIC Threads::Threads PRIVATE ZLIB::ZLIB)
target_include_directories(record PUBLIC ${CRANEASSIST_ROOT})

# Tests: GoogleTest beside the module, with a reader of their own (test/mcap_check) that
# walks every record, offset and CRC; and the cross-check with @mcap/core (web/test/mcap_read.mjs).
add_executable(record_test test/mcap_check.cpp test/mcap_writer_test.cpp test/recorder_test.cpp)
target_link_libraries(record_test PRIVATE record ZLIB::ZLIB GTest::gtest_main)
gtest_discover_tests(record_test TEST_PREFIX "record." DISCOVERY_TIMEOUT 60)

add_executable(record_write_sample test/write_sample.cpp)
target_link_libraries(record_write_sample PRIVATE record nlohmann_json::nlohmann_json)

# Skipped (77) where Node.js or web/node_modules/@mcap/core is missing; `npm ci` in web/ installs it.
set(RECORD_SAMPLE ${CMAKE_CURRENT_BINARY_DIR}/sample.mcap)
add_test(NAME record.mcap_read_by_mcap_core
         COMMAND sh -c "command -v node >/dev/null && test -d node_modules/@mcap/core || { echo 'node or web/node_modules/@mcap/core missing (npm ci in web/): skipped'; exit 77; }; rm -f \"$1\" \"$1.json\" && \"$0\" \"$1\" && node test/mcap_read.mjs \"$1\" > \"$1.json\" && \"$0\" --expect \"$1\" \"$1.json\""
                 $<TARGET_FILE:record_write_sample> ${RECORD_SAMPLE}
         WORKING_DIRECTORY ${CRANEASSIST_ROOT}/web)
set_tests_properties(record.mcap_read_by_mcap_core PROPERTIES SKIP_RETURN_CODE 77)
