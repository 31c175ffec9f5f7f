include(GoogleTest)

# One test binary per layer keeps link times down on 2 cores.
function(tif_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gmock GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE TIF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

tif_test(models_test
  SOURCES models/mlp_test.cc models/lof_test.cc models/detectors_test.cc models/features_test.cc models/recovery_test.cc models/agent_filter_test.cc models/dynamics_model_test.cc models/placement_test.cc
    models/periodic_fields_test.cc
    models/stored_format_test.cc models/residual_window_test.cc
  LIBS tif_models tif_common)

tif_test(sim_test
  SOURCES sim/formation_test.cc sim/swarm_env_test.cc sim/mappo_test.cc sim/compromise_test.cc
    sim/policy_format_test.cc
  LIBS tif_sim tif_models tif_common)

add_test(NAME tif_detect_parity
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/tif_detect_parity.py
          $<TARGET_FILE:tif-detect> ${PROJECT_SOURCE_DIR})

# The store's formats and the spec defaults need only the service core: a small binary, apart
# from server_test.
tif_test(server_store_test
  SOURCES server/detector_store_format_test.cc server/spec_defaults_test.cc
  LIBS tif_server_core tif_models tif_common)

tif_test(server_test
  SOURCES server/trust_service_test.cc server/tls_test.cc server/hostile_input_test.cc server/call_lifecycle_test.cc
    server/service_core_test.cc server/rest_offload_test.cc server/rest_routes_test.cc
  LIBS tif_client tif_server tif_sim tif_models tif_common PkgConfig::HTTPLIB)
target_compile_definitions(server_test PRIVATE TIF_HEALTH_BIN="$<TARGET_FILE:tif-health>")
add_dependencies(server_test tif-health)

tif_test(integration_test
  SOURCES integration/server_process_test.cc
  LIBS tif_client tif_server tif_proto tif_health_proto tif_sim tif_models tif_common
    PkgConfig::HTTPLIB)
target_compile_definitions(integration_test PRIVATE TIF_SERVER_BIN="$<TARGET_FILE:tif-server>")
add_dependencies(integration_test tif-server)

tif_test(client_test
  SOURCES client/adaptive_attack_test.cc client/evaluation_test.cc client/grid_test.cc
          client/kalman_calibration_test.cc
  LIBS tif_client tif_embedded_server)

add_test(NAME deployment_check
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/deployment_check.sh ${PROJECT_SOURCE_DIR}
          ${CMAKE_BINARY_DIR}/bin)

# The Python package (client/python) against real servers, its install (offline, from
# pyproject.toml) in a fresh virtual environment with the README's quickstart, and mypy --strict
# on it.
add_test(NAME python_package
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/python_package_test.py
          ${CMAKE_BINARY_DIR}/bin ${CMAKE_BINARY_DIR}/python)
set_tests_properties(python_package PROPERTIES TIMEOUT 300)
add_test(NAME python_install
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/python_install_test.py
          ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bin)
set_tests_properties(python_install PROPERTIES TIMEOUT 600)
# Its offline unit tests (pytest, no server: an in-process stand-in for the service) on the
# package as assembled in build/python.
add_test(NAME python_unit
  COMMAND /usr/bin/python3 -m pytest -q ${PROJECT_SOURCE_DIR}/client/python/tests)
set_tests_properties(python_unit PROPERTIES
  ENVIRONMENT "TIF_PYTHON_DIR=${CMAKE_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1")
add_test(NAME python_mypy
  COMMAND mypy --strict --config-file ${PROJECT_SOURCE_DIR}/client/python/mypy.ini -p tif_trust
  WORKING_DIRECTORY ${CMAKE_BINARY_DIR}/python)

add_test(NAME monitoring
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/monitoring_test.py
          ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bin ${CMAKE_BINARY_DIR}/python)
set_tests_properties(monitoring PROPERTIES TIMEOUT 300)

tif_test(fault_test
  SOURCES integration/crash_restart_test.cc integration/space_service_test.cc
  LIBS tif_client tif_server tif_proto tif_sim tif_models tif_common)
target_compile_definitions(fault_test PRIVATE TIF_SERVER_BIN="$<TARGET_FILE:tif-server>")
add_dependencies(fault_test tif-server)

# The soak: 16 concurrent clients (a filter stream and a unary caller each) for 50 s after a
# 10 s warm-up against a spawned tif-server; fails on any error or on memory growth past 10%.
add_test(NAME soak
  COMMAND $<TARGET_FILE:load_tool> --spawn $<TARGET_FILE:tif-server> --clients 16
          --agents_per_client 4 --warmup_s 10 --duration_s 50 --max_rss_growth 0.10
          --policy ${PROJECT_SOURCE_DIR}/models/policy_3drones.tifp)
set_tests_properties(soak PROPERTIES RUN_SERIAL TRUE TIMEOUT 300)

# Concurrency without the transport: the binary scripts/sanitize runs under ThreadSanitizer.
tif_test(concurrency_test
  SOURCES server/concurrency_test.cc
  LIBS tif_client tif_server tif_sim tif_models tif_common)

# docs/design.md's layering ("Conventions"), on the sources' includes (the core transport-free, the adapters apart
# and reaching the service only through the service core, the client library without the
# server, the server without the client), and its rules against trees that break them.
add_test(NAME layering
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/layering_check.py
          ${PROJECT_SOURCE_DIR})
add_test(NAME layering_rules
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/layering_check.py --self-test)

# No function body over 60 lines in models/, server/, client/, sim/ (scripts/long_functions.allow
# lists the files excused for now), and the checker's parser against small sources.
add_test(NAME long_functions
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/long_functions ${PROJECT_SOURCE_DIR})
add_test(NAME long_functions_rules
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/long_functions --self-test)

# The REST API's OpenAPI document: generated from the proto, every declared route and status
# exercised against a real server, every answer validated against its schema.
add_test(NAME openapi
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/openapi_test.py
          ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bin ${CMAKE_BINARY_DIR}/python)
set_tests_properties(openapi PROPERTIES TIMEOUT 300)

# v1 wire compatibility: earlier releases' protos field by field, and their clients run
# against today's server.
add_test(NAME api_compat
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/api_compat_test.py
          ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bin)
set_tests_properties(api_compat PROPERTIES TIMEOUT 300)

# tif-client takes the swarm size and dimension from the policy file (a 4-drone 2D policy and a
# 3-drone 3D parameter-sharing one, each on a one-scenario grid through the embedded service).
add_test(NAME client_swarm_size
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/client_swarm_size_test.sh ${CMAKE_BINARY_DIR}/bin
          4 2)
add_test(NAME client_swarm_3d
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/client_swarm_size_test.sh ${CMAKE_BINARY_DIR}/bin
          3 3 --share_parameters)
set_tests_properties(client_swarm_size client_swarm_3d PROPERTIES TIMEOUT 300)

# The foreign simulator family (foreign/): a smoke run through the public API only, which fails
# if the harness computes nonsense (oracle F1 not 1, the unfiltered arm flagging, random values
# not hurting an unfiltered formation), and its offline unit tests.
add_test(NAME foreign_family_smoke
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/foreign/run_family.py --quick
          --server ${CMAKE_BINARY_DIR}/bin/tif-server --python ${CMAKE_BINARY_DIR}/python
          --out ${CMAKE_CURRENT_BINARY_DIR}/foreign_family_smoke)
set_tests_properties(foreign_family_smoke PROPERTIES TIMEOUT 300)
add_test(NAME foreign_family_unit
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/foreign/test_family.py)
set_tests_properties(foreign_family_unit PROPERTIES TIMEOUT 300)
