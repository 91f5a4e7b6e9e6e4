# fleet/: fleet telemetry over MQTT (issue 19). MqttPublisher publishes one crane's online
# state, status, health and events to a broker through libmosquitto, on a thread of its
# own, from bounded queues that callers push into. Its only dependencies are libmosquitto
# and nlohmann-json; libmosquitto's header stays inside mqtt_publisher.cpp.
pkg_check_modules(MOSQUITTO QUIET IMPORTED_TARGET libmosquitto)
craneassist_require(MOSQUITTO_FOUND "libmosquitto" libmosquitto-dev)

add_library(craneassist_fleet fleet_config.cpp mqtt_publisher.cpp)
target_include_directories(craneassist_fleet PUBLIC ${CRANEASSIST_ROOT})
target_link_libraries(craneassist_fleet PUBLIC nlohmann_json::nlohmann_json Threads::Threads PRIVATE PkgConfig::MOSQUITTO)

# A local mosquitto on a free port and a subscriber that keeps what it receives: for the
# tests and for `craneassist bench fleet` (server/bench/bench_fleet.cpp).
add_library(craneassist_fleet_local local/broker.cpp local/subscriber.cpp)
target_include_directories(craneassist_fleet_local PUBLIC ${CRANEASSIST_ROOT})
target_link_libraries(craneassist_fleet_local PUBLIC nlohmann_json::nlohmann_json Threads::Threads PRIVATE PkgConfig::MOSQUITTO)

# Tests against a real mosquitto (started and stopped by each test on free ports; skipped
# where /usr/sbin/mosquitto is missing). The threaded label: they run on wall-clock time.
add_executable(fleet_test test/tcp_proxy.cpp test/fleet_config_test.cpp
                          test/mqtt_publisher_test.cpp test/mqtt_security_test.cpp)
target_link_libraries(fleet_test PRIVATE craneassist_fleet craneassist_fleet_local PkgConfig::MOSQUITTO GTest::gtest_main)
target_compile_definitions(fleet_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
# Designated initializers of SubscriberOptions leave the other fields at their defaults on purpose.
target_compile_options(fleet_test PRIVATE -Wno-missing-field-initializers)
gtest_discover_tests(fleet_test TEST_PREFIX "fleet." DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 120 LABELS threaded ${CRANEASSIST_REALTIME_TEST_PROPERTIES})
