add_library(tif_sim
  baseline_recorder.cc
  compromise.cc
  controller.cc
  false_positive_report.cc
  formation.cc
  swarm_env.cc
  episode_metrics.cc
  evaluation.cc
  mappo_policy.cc
  mappo_trainer.cc
)
target_link_libraries(tif_sim PUBLIC tif_models PRIVATE tif_common absl::str_format)
find_package(Threads REQUIRED)
target_link_libraries(tif_sim PRIVATE Threads::Threads)

add_executable(tif-sim tif_sim_main.cc)
target_link_libraries(tif-sim PRIVATE tif_sim absl::flags absl::flags_parse absl::flags_usage
  absl::str_format)
