# libFuzzer targets (clang only; configured by scripts/fuzz with -DTIF_FUZZ=ON and clang++).
# Every project library is then built with -fsanitize=fuzzer-no-link,address,undefined, and the
# targets link the fuzzer's main.
foreach(target fuzz_request_decoding fuzz_rest fuzz_detector_decoding fuzz_features)
  add_executable(${target} ${target}.cc)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(fuzz_request_decoding PRIVATE tif_server tif_models)
target_link_libraries(fuzz_rest PRIVATE tif_server tif_models PkgConfig::HTTPLIB)
target_link_libraries(fuzz_detector_decoding PRIVATE tif_models)
target_link_libraries(fuzz_features PRIVATE tif_models)

add_executable(make_seed_corpora make_seed_corpora.cc)
target_include_directories(make_seed_corpora PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(make_seed_corpora PRIVATE tif_server tif_models tif_common)
